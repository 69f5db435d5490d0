#include "tools/dataset/hdf5_io.hpp"

#include <algorithm>
#include <cstring>
#include <stdexcept>

namespace tether::h5 {

namespace {
hid_t check(hid_t id, const std::string& what) {
  if (id < 0) throw std::runtime_error("HDF5: " + what + " failed");
  return id;
}
void check(herr_t r, const std::string& what, int) {
  if (r < 0) throw std::runtime_error("HDF5: " + what + " failed");
}
Handle dataspace(size_t rows, size_t cols) {
  hsize_t dims[2] = {rows, cols};
  return Handle(H5Screate_simple(cols == 0 ? 1 : 2, dims, nullptr), H5Sclose, "dataspace");
}
Handle fixed_string_type(size_t len) {
  Handle t(H5Tcopy(H5T_C_S1), H5Tclose, "string type");
  check(H5Tset_size(t.id(), std::max<size_t>(len, 1)), "string size", 0);
  check(H5Tset_strpad(t.id(), H5T_STR_NULLPAD), "string pad", 0);
  return t;
}
}  // namespace

Handle::Handle(hid_t id, herr_t (*close)(hid_t), const std::string& what) : id_(check(id, what)), close_(close) {}
Handle::Handle(Handle&& o) noexcept : id_(o.id_), close_(o.close_) {
  o.id_ = -1;
}
Handle& Handle::operator=(Handle&& o) noexcept {
  if (this != &o) {
    if (id_ >= 0 && close_) close_(id_);
    id_ = o.id_;
    close_ = o.close_;
    o.id_ = -1;
  }
  return *this;
}
Handle::~Handle() {
  if (id_ >= 0 && close_) close_(id_);
}

Handle create_file(const std::string& path) {
  return Handle(H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT), H5Fclose, "create " + path);
}
Handle open_file(const std::string& path) {
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);  // our exceptions say what failed; no HDF5 stack dumps
  return Handle(H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), H5Fclose, "open " + path);
}
Handle create_group(hid_t parent, const std::string& name) {
  return Handle(H5Gcreate2(parent, name.c_str(), H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose, "create group " + name);
}
Handle open_group(hid_t parent, const std::string& name) {
  return Handle(H5Gopen2(parent, name.c_str(), H5P_DEFAULT), H5Gclose, "open group " + name);
}
void write_doubles(hid_t parent, const std::string& name, const std::vector<double>& v, size_t rows, size_t cols) {
  if (v.size() != rows * std::max<size_t>(cols, 1)) throw std::runtime_error("HDF5: " + name + ": size does not match its shape");
  Handle space = dataspace(rows, cols);
  Handle d(H5Dcreate2(parent, name.c_str(), H5T_IEEE_F64LE, space.id(), H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Dclose,
           "create " + name);
  check(H5Dwrite(d.id(), H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data()), "write " + name, 0);
}

void write_bytes(hid_t parent, const std::string& name, const std::vector<uint8_t>& v) {
  Handle space = dataspace(v.size(), 0);
  Handle d(H5Dcreate2(parent, name.c_str(), H5T_STD_U8LE, space.id(), H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Dclose,
           "create " + name);
  check(H5Dwrite(d.id(), H5T_NATIVE_UINT8, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data()), "write " + name, 0);
}

void write_strings(hid_t parent, const std::string& name, const std::vector<std::string>& v) {
  size_t len = 1;
  for (const auto& s : v) len = std::max(len, s.size());
  std::vector<char> buf(len * v.size(), '\0');
  for (size_t i = 0; i < v.size(); ++i) std::memcpy(buf.data() + i * len, v[i].data(), v[i].size());
  Handle type = fixed_string_type(len);
  Handle space = dataspace(v.size(), 0);
  Handle d(H5Dcreate2(parent, name.c_str(), type.id(), space.id(), H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Dclose,
           "create " + name);
  if (!v.empty()) check(H5Dwrite(d.id(), type.id(), H5S_ALL, H5S_ALL, H5P_DEFAULT, buf.data()), "write " + name, 0);
}

std::vector<double> read_doubles(hid_t parent, const std::string& name, size_t& rows, size_t& cols) {
  Handle d(H5Dopen2(parent, name.c_str(), H5P_DEFAULT), H5Dclose, "open dataset " + name);
  Handle space(H5Dget_space(d.id()), H5Sclose, "space of " + name);
  hsize_t dims[2] = {0, 0};
  const int rank = H5Sget_simple_extent_ndims(space.id());
  if (rank < 1 || rank > 2) throw std::runtime_error("HDF5: " + name + " is not 1-D or 2-D");
  H5Sget_simple_extent_dims(space.id(), dims, nullptr);
  rows = dims[0];
  cols = rank == 2 ? dims[1] : 0;
  std::vector<double> v(rows * std::max<size_t>(cols, 1));
  if (!v.empty()) check(H5Dread(d.id(), H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data()), "read " + name, 0);
  return v;
}

std::vector<std::string> read_strings(hid_t parent, const std::string& name) {
  Handle d(H5Dopen2(parent, name.c_str(), H5P_DEFAULT), H5Dclose, "open dataset " + name);
  Handle type(H5Dget_type(d.id()), H5Tclose, "type of " + name);
  if (H5Tis_variable_str(type.id()) > 0)
    throw std::runtime_error("HDF5: " + name + ": variable-length strings are not read here");
  const size_t len = H5Tget_size(type.id());
  Handle space(H5Dget_space(d.id()), H5Sclose, "space of " + name);
  hsize_t n = 0;
  H5Sget_simple_extent_dims(space.id(), &n, nullptr);
  std::vector<char> buf(len * n);
  if (n) check(H5Dread(d.id(), type.id(), H5S_ALL, H5S_ALL, H5P_DEFAULT, buf.data()), "read " + name, 0);
  std::vector<std::string> out;
  for (hsize_t i = 0; i < n; ++i) {
    const char* s = buf.data() + i * len;
    out.emplace_back(s, strnlen(s, len));
  }
  return out;
}

void set_attr(hid_t obj, const std::string& name, const std::string& value) {
  Handle type(H5Tcopy(H5T_C_S1), H5Tclose, "string type");
  check(H5Tset_size(type.id(), H5T_VARIABLE), "string size", 0);
  check(H5Tset_cset(type.id(), H5T_CSET_UTF8), "string cset", 0);
  Handle space(H5Screate(H5S_SCALAR), H5Sclose, "scalar space");
  Handle a(H5Acreate2(obj, name.c_str(), type.id(), space.id(), H5P_DEFAULT, H5P_DEFAULT), H5Aclose, "attribute " + name);
  const char* p = value.c_str();
  check(H5Awrite(a.id(), type.id(), &p), "write attribute " + name, 0);
}

void set_attr(hid_t obj, const std::string& name, int64_t value) {
  Handle space(H5Screate(H5S_SCALAR), H5Sclose, "scalar space");
  Handle a(H5Acreate2(obj, name.c_str(), H5T_STD_I64LE, space.id(), H5P_DEFAULT, H5P_DEFAULT), H5Aclose, "attribute " + name);
  check(H5Awrite(a.id(), H5T_NATIVE_INT64, &value), "write attribute " + name, 0);
}

void set_attr(hid_t obj, const std::string& name, double value) {
  Handle space(H5Screate(H5S_SCALAR), H5Sclose, "scalar space");
  Handle a(H5Acreate2(obj, name.c_str(), H5T_IEEE_F64LE, space.id(), H5P_DEFAULT, H5P_DEFAULT), H5Aclose, "attribute " + name);
  check(H5Awrite(a.id(), H5T_NATIVE_DOUBLE, &value), "write attribute " + name, 0);
}

void set_attr(hid_t obj, const std::string& name, const std::vector<double>& value) {
  Handle space = dataspace(value.size(), 0);
  Handle a(H5Acreate2(obj, name.c_str(), H5T_IEEE_F64LE, space.id(), H5P_DEFAULT, H5P_DEFAULT), H5Aclose, "attribute " + name);
  check(H5Awrite(a.id(), H5T_NATIVE_DOUBLE, value.data()), "write attribute " + name, 0);
}

}  // namespace tether::h5
