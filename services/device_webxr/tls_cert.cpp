#include "services/device_webxr/tls_cert.hpp"

#include <arpa/inet.h>
#include <openssl/evp.h>
#include <openssl/pem.h>
#include <openssl/x509.h>
#include <openssl/x509v3.h>
#include <sys/stat.h>

#include <cstdio>
#include <filesystem>
#include <functional>
#include <memory>
#include <stdexcept>

namespace tether {

namespace {
template <class T, void (*F)(T*)>
struct Free {
  void operator()(T* p) const { F(p); }
};
using Key = std::unique_ptr<EVP_PKEY, Free<EVP_PKEY, EVP_PKEY_free>>;
using Cert = std::unique_ptr<X509, Free<X509, X509_free>>;

void add_ext(X509* cert, int nid, const std::string& value) {
  X509V3_CTX ctx;
  X509V3_set_ctx_nodb(&ctx);
  X509V3_set_ctx(&ctx, cert, cert, nullptr, nullptr, 0);
  X509_EXTENSION* ext = X509V3_EXT_conf_nid(nullptr, &ctx, nid, value.c_str());
  if (!ext) throw std::runtime_error("tls: the certificate extension \"" + value + "\" is refused");
  X509_add_ext(cert, ext, -1);
  X509_EXTENSION_free(ext);
}

void write_pem(const std::string& path, mode_t mode, const std::function<int(FILE*)>& write) {
  const std::string tmp = path + ".tmp";
  FILE* f = std::fopen(tmp.c_str(), "w");
  if (!f) throw std::runtime_error("tls: cannot write " + tmp);
  chmod(tmp.c_str(), mode);
  const bool ok = write(f) == 1;
  if (std::fclose(f) != 0 || !ok) throw std::runtime_error("tls: cannot write " + tmp);
  std::filesystem::rename(tmp, path);
}
}  // namespace

TlsFiles ensure_self_signed(const std::string& dir, const std::vector<std::string>& names) {
  TlsFiles files{dir + "/cert.pem", dir + "/key.pem", false};
  if (std::filesystem::exists(files.cert_pem) && std::filesystem::exists(files.key_pem)) return files;
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) throw std::runtime_error("tls: cannot make " + dir + ": " + ec.message());

  Key key(EVP_EC_gen("P-256"));
  if (!key) throw std::runtime_error("tls: cannot make an EC P-256 key");
  Cert cert(X509_new());
  X509_set_version(cert.get(), 2);  // v3
  ASN1_INTEGER_set(X509_get_serialNumber(cert.get()), static_cast<long>(time(nullptr)));
  X509_gmtime_adj(X509_getm_notBefore(cert.get()), -3600);
  X509_gmtime_adj(X509_getm_notAfter(cert.get()), 10L * 365 * 24 * 3600);
  X509_set_pubkey(cert.get(), key.get());
  X509_NAME* name = X509_get_subject_name(cert.get());
  X509_NAME_add_entry_by_txt(name, "O", MBSTRING_ASC, reinterpret_cast<const unsigned char*>("Tether"), -1, -1, 0);
  X509_NAME_add_entry_by_txt(name, "CN", MBSTRING_ASC, reinterpret_cast<const unsigned char*>("tether-device-webxr"), -1, -1, 0);
  X509_set_issuer_name(cert.get(), name);
  std::string san;
  for (const auto& n : names) {
    in_addr a{};
    if (!san.empty()) san += ",";
    san += inet_pton(AF_INET, n.c_str(), &a) == 1 ? "IP:" : "DNS:";
    san += n;
  }
  if (san.empty()) san = "DNS:localhost,IP:127.0.0.1";
  add_ext(cert.get(), NID_subject_alt_name, san);
  // A self-signed root a headset can be told to trust as an authority, and a server certificate.
  add_ext(cert.get(), NID_basic_constraints, "critical,CA:TRUE,pathlen:0");
  add_ext(cert.get(), NID_key_usage, "critical,digitalSignature,keyCertSign");
  add_ext(cert.get(), NID_ext_key_usage, "serverAuth");
  add_ext(cert.get(), NID_subject_key_identifier, "hash");
  if (X509_sign(cert.get(), key.get(), EVP_sha256()) == 0) throw std::runtime_error("tls: cannot sign the certificate");

  write_pem(files.key_pem, 0600,
            [&](FILE* f) { return PEM_write_PrivateKey(f, key.get(), nullptr, nullptr, 0, nullptr, nullptr); });
  write_pem(files.cert_pem, 0644, [&](FILE* f) { return PEM_write_X509(f, cert.get()); });
  files.created = true;
  return files;
}

std::string certificate_fingerprint(const std::string& cert_pem_path) {
  FILE* f = std::fopen(cert_pem_path.c_str(), "r");
  if (!f) return "";
  Cert cert(PEM_read_X509(f, nullptr, nullptr, nullptr));
  std::fclose(f);
  if (!cert) return "";
  unsigned char md[EVP_MAX_MD_SIZE];
  unsigned int n = 0;
  X509_digest(cert.get(), EVP_sha256(), md, &n);
  std::string out;
  char hex[4];
  for (unsigned i = 0; i < n; ++i) {
    std::snprintf(hex, sizeof hex, i ? ":%02X" : "%02X", md[i]);
    out += hex;
  }
  return out;
}

}  // namespace tether
