#pragma once
// Where tether-device-evdev's input events come from:
//   - EvdevDeviceSource: a /dev/input/eventN device through libevdev (non-blocking, SYN_DROPPED
//     resynced as libevdev documents, -ENODEV = unplugged), with the device's own axis ranges;
//   - StreamSource: raw kernel `struct input_event` records from a file or a pipe (what
//     `cat /dev/input/eventN > rec.bin` records), replayed at their recorded pace: the first
//     event is due at the first poll; the end of the stream, after its last event, is an
//     unplug. No /dev/uinput exists here: the tests use this.
#include <memory>
#include <string>
#include <vector>

#include "services/device_evdev/evdev_core.hpp"

struct libevdev;

namespace tether {

class EventSource {
 public:
  virtual ~EventSource() = default;
  // Every event due by now (a stream: by its recorded pace).
  virtual std::vector<InputEvent> poll(Micros now_us) = 0;
  virtual SourceState state() const = 0;
  virtual const std::string& reason() const = 0;  // why not kOk
  // Tells the core the device's own axis ranges (real devices only).
  virtual void describe(EvdevCore& /*core*/) const {}
};

class StreamSource final : public EventSource {
 public:
  // path "-" = stdin. Throws std::runtime_error("<path>: ...") when it cannot be opened.
  explicit StreamSource(const std::string& path);
  ~StreamSource() override;
  std::vector<InputEvent> poll(Micros now_us) override;
  SourceState state() const override { return state_; }
  const std::string& reason() const override { return reason_; }

 private:
  int fd_ = -1;
  std::string path_;
  std::vector<uint8_t> buffer_;
  std::vector<InputEvent> queued_;
  size_t next_ = 0;  // the first queued event not yet due
  Micros first_event_us_ = -1, start_us_ = -1;
  SourceState state_ = SourceState::kOk;
  std::string reason_;
  bool eof_ = false;
};

class EvdevDeviceSource final : public EventSource {
 public:
  // Throws std::runtime_error("<path>: ...") when the device cannot be opened or is not evdev.
  explicit EvdevDeviceSource(const std::string& path);
  ~EvdevDeviceSource() override;
  std::vector<InputEvent> poll(Micros now_us) override;
  SourceState state() const override { return state_; }
  const std::string& reason() const override { return reason_; }
  void describe(EvdevCore& core) const override;
  std::string name() const;

 private:
  int fd_ = -1;
  std::string path_;
  libevdev* dev_ = nullptr;
  SourceState state_ = SourceState::kOk;
  std::string reason_;
};

// "/dev/input/event3: Logitech Gamepad F310 (046d:c21d)" for every device that opens.
std::vector<std::string> list_input_devices();

}  // namespace tether
