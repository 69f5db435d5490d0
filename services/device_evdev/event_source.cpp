#include "services/device_evdev/event_source.hpp"

#include <fcntl.h>
#include <libevdev/libevdev.h>
#include <linux/input.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <stdexcept>

namespace tether {

StreamSource::StreamSource(const std::string& path) : path_(path) {
  fd_ = path == "-" ? dup(STDIN_FILENO) : ::open(path.c_str(), O_RDONLY | O_NONBLOCK);
  if (fd_ < 0) throw std::runtime_error(path + ": cannot open the event stream (" + std::strerror(errno) + ")");
  fcntl(fd_, F_SETFL, fcntl(fd_, F_GETFL) | O_NONBLOCK);
}

StreamSource::~StreamSource() {
  if (fd_ >= 0) ::close(fd_);
}

std::vector<InputEvent> StreamSource::poll(Micros now) {
  if (start_us_ < 0) start_us_ = now;
  while (!eof_ && state_ == SourceState::kOk) {
    uint8_t chunk[64 * sizeof(input_event)];
    const ssize_t n = ::read(fd_, chunk, sizeof chunk);
    if (n > 0) {
      buffer_.insert(buffer_.end(), chunk, chunk + n);
    } else if (n == 0) {
      eof_ = true;
    } else if (errno == EAGAIN || errno == EWOULDBLOCK) {
      break;
    } else if (errno != EINTR) {
      state_ = SourceState::kError;
      reason_ = path_ + ": read error (" + std::strerror(errno) + ")";
    }
  }
  size_t used = 0;
  for (; used + sizeof(input_event) <= buffer_.size(); used += sizeof(input_event)) {
    input_event raw;
    std::memcpy(&raw, buffer_.data() + used, sizeof raw);
    queued_.push_back({static_cast<Micros>(raw.input_event_sec) * 1'000'000 + static_cast<Micros>(raw.input_event_usec), raw.type,
                       raw.code, raw.value});
  }
  buffer_.erase(buffer_.begin(), buffer_.begin() + static_cast<std::ptrdiff_t>(used));
  // A whole recording may be queued: keep an index into it rather than erasing its front each poll.
  std::vector<InputEvent> due;
  for (; next_ < queued_.size(); ++next_) {
    if (first_event_us_ < 0) first_event_us_ = queued_[next_].utime;
    if (queued_[next_].utime - first_event_us_ > now - start_us_) break;
    due.push_back(queued_[next_]);
  }
  if (next_ == queued_.size()) {
    queued_.clear();
    next_ = 0;
  }
  // The end comes after the last event, not with it: a file's last frame is still delivered.
  if (eof_ && queued_.empty() && due.empty() && state_ == SourceState::kOk) {
    state_ = SourceState::kEnded;
    reason_ = path_ + ": the event stream ended (unplugged)" + (buffer_.empty() ? "" : ", with a partial event");
  }
  return due;
}

EvdevDeviceSource::EvdevDeviceSource(const std::string& path) : path_(path) {
  fd_ = ::open(path.c_str(), O_RDONLY | O_NONBLOCK);
  if (fd_ < 0) throw std::runtime_error(path + ": cannot open (" + std::strerror(errno) + "; is the user in group 'input'?)");
  const int rc = libevdev_new_from_fd(fd_, &dev_);
  if (rc < 0) {
    ::close(fd_);
    throw std::runtime_error(path + ": not an evdev device (" + std::strerror(-rc) + ")");
  }
}

EvdevDeviceSource::~EvdevDeviceSource() {
  if (dev_) libevdev_free(dev_);
  if (fd_ >= 0) ::close(fd_);
}

std::string EvdevDeviceSource::name() const {
  return libevdev_get_name(dev_) ? libevdev_get_name(dev_) : "?";
}

void EvdevDeviceSource::describe(EvdevCore& core) const {
  for (const auto& a : core.map().axes)
    if (a.type == EV_ABS && libevdev_has_event_code(dev_, EV_ABS, a.code))
      if (const input_absinfo* info = libevdev_get_abs_info(dev_, a.code))
        core.set_axis_range(EV_ABS, a.code, info->minimum, info->maximum);
}

std::vector<InputEvent> EvdevDeviceSource::poll(Micros) {
  std::vector<InputEvent> out;
  if (state_ != SourceState::kOk) return out;
  unsigned flags = LIBEVDEV_READ_FLAG_NORMAL;
  for (;;) {
    input_event ev;
    const int rc = libevdev_next_event(dev_, flags, &ev);
    if (rc == -EAGAIN) {
      if (flags == LIBEVDEV_READ_FLAG_SYNC) {  // resync done: back to normal reads
        flags = LIBEVDEV_READ_FLAG_NORMAL;
        continue;
      }
      break;
    }
    if (rc == LIBEVDEV_READ_STATUS_SYNC && flags == LIBEVDEV_READ_FLAG_NORMAL) {
      // SYN_DROPPED: the core throws the incomplete frame away (the marker and an empty report
      // end its discard), then libevdev's sync events bring it to the device's state.
      out.push_back({0, EV_SYN, SYN_DROPPED, 0});
      out.push_back({0, EV_SYN, SYN_REPORT, 0});
      flags = LIBEVDEV_READ_FLAG_SYNC;
      continue;
    }
    if (rc < 0 && rc != -EAGAIN) {
      state_ = rc == -ENODEV ? SourceState::kEnded : SourceState::kError;
      reason_ = path_ + (rc == -ENODEV ? ": unplugged" : std::string(": read error (") + std::strerror(-rc) + ")");
      break;
    }
    out.push_back({static_cast<Micros>(ev.input_event_sec) * 1'000'000 + static_cast<Micros>(ev.input_event_usec), ev.type,
                   ev.code, ev.value});
  }
  return out;
}

std::vector<std::string> list_input_devices() {
  std::vector<std::string> out;
  std::error_code ec;
  for (const auto& e : std::filesystem::directory_iterator("/dev/input", ec)) {
    const std::string p = e.path().string();
    if (p.find("/event") == std::string::npos) continue;
    try {
      EvdevDeviceSource s(p);
      out.push_back(p + ": " + s.name());
    } catch (const std::exception& ex) {
      out.push_back(ex.what());
    }
  }
  std::sort(out.begin(), out.end());
  return out;
}

}  // namespace tether
