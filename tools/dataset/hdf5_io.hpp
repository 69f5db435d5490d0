#pragma once
// A thin RAII layer over the HDF5 C library (libhdf5): just what the robomimic layout needs
// (groups, 1-D/2-D float64 and uint8 datasets, fixed-length string arrays, scalar attributes).
// Every failure throws std::runtime_error naming the object.
#include <hdf5.h>

#include <string>
#include <vector>

namespace tether::h5 {

class Handle {
 public:
  Handle() = default;
  Handle(hid_t id, herr_t (*close)(hid_t), const std::string& what);
  Handle(Handle&& o) noexcept;
  Handle& operator=(Handle&& o) noexcept;
  Handle(const Handle&) = delete;
  ~Handle();
  hid_t id() const { return id_; }

 private:
  hid_t id_ = -1;
  herr_t (*close_)(hid_t) = nullptr;
};

Handle create_file(const std::string& path);  // truncates
Handle open_file(const std::string& path);    // read-only
Handle create_group(hid_t parent, const std::string& name);
Handle open_group(hid_t parent, const std::string& name);

// rows x cols (cols = 0: a 1-D dataset of rows values).
void write_doubles(hid_t parent, const std::string& name, const std::vector<double>& v, size_t rows, size_t cols);
void write_bytes(hid_t parent, const std::string& name, const std::vector<uint8_t>& v);
void write_strings(hid_t parent, const std::string& name,
                   const std::vector<std::string>& v);  // fixed-length, like robomimic's masks
// Reads any float dataset as float64; shape out.
std::vector<double> read_doubles(hid_t parent, const std::string& name, size_t& rows, size_t& cols);
std::vector<std::string> read_strings(hid_t parent, const std::string& name);

void set_attr(hid_t obj, const std::string& name, const std::string& value);  // variable-length UTF-8
void set_attr(hid_t obj, const std::string& name, int64_t value);
void set_attr(hid_t obj, const std::string& name, double value);
void set_attr(hid_t obj, const std::string& name, const std::vector<double>& value);

}  // namespace tether::h5
