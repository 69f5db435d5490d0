#pragma once
// The self-signed certificate tether-device-webxr serves: WebXR needs a secure context, and a
// headset reaches the robot PC by its LAN address, which no public authority certifies. Made
// once (EC P-256, 10 years, subjectAltName for every name and address given) and kept, so a
// headset that was told to trust it keeps trusting it. OpenSSL (libssl-dev), no openssl CLI.
#include <string>
#include <vector>

namespace tether {

struct TlsFiles {
  std::string cert_pem, key_pem;
  bool created = false;  // made now (else found)
};

// DIR/cert.pem and DIR/key.pem (0600): loaded when both exist, else made for names (DNS names
// and IPv4 addresses, e.g. {"localhost", "127.0.0.1", "192.168.1.20"}). Throws std::runtime_error
// with one line when DIR cannot be made or written.
TlsFiles ensure_self_signed(const std::string& dir, const std::vector<std::string>& names);

// The certificate's SHA-256 fingerprint, AA:BB:..., as a headset's browser shows it.
std::string certificate_fingerprint(const std::string& cert_pem_path);

}  // namespace tether
