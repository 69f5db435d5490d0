// tether-device-evdev: joysticks, gamepads and SpaceMice (Linux evdev) as a rate device.
#include <iostream>

#include "common/cli.hpp"
#include "common/runtime.hpp"
#include "services/device_evdev/evdev_node.hpp"

int main(int argc, char** argv) {
  CLI::App app(
      "Publishes TETHER_DEVICE from an evdev joystick, gamepad or SpaceMouse (a twist with a deadman; rate control), "
      "or from a recorded input_event stream; unplug, read errors and a frozen device read as tracking LOST.",
      "tether-device-evdev");
  tether::CommonFlags flags;
  tether::add_common_flags(app, flags, true);
  std::string map_path, device, stream;
  bool list = false;
  app.add_option("--map", map_path, "device map (deploy/devices/gamepad.toml, spacemouse.toml)");
  app.add_option("--device", device, "an evdev device, /dev/input/eventN");
  app.add_option("--stream", stream, "raw struct input_event records from a file or pipe ('-' = stdin), replayed at their pace");
  app.add_flag("--list", list, "list the input devices that open, and exit");
  app.get_option("--device")->excludes("--stream");
  return tether::run_main(app, argc, argv, [&] {
    if (list) {
      const auto devices = tether::list_input_devices();
      for (const auto& d : devices) std::cout << d << "\n";
      if (devices.empty()) std::cout << "no /dev/input/event* devices\n";
      return 0;
    }
    if (map_path.empty()) map_path = flags.config_path;  // the map is this binary's config
    if (map_path.empty()) throw tether::ConfigError("--map is required");
    if (device.empty() == stream.empty()) throw tether::ConfigError("give one of --device or --stream");
    tether::DeviceMap map = tether::DeviceMap::load(map_path);
    std::unique_ptr<tether::EventSource> source;
    if (!device.empty())
      source = std::make_unique<tether::EvdevDeviceSource>(device);
    else
      source = std::make_unique<tether::StreamSource>(stream);
    tether::EvdevNode node(std::move(map), std::move(source));
    tether::RealtimeOptions rt;
    if (!flags.lcm_url.empty()) rt.lcm_url = flags.lcm_url;
    return tether::run_realtime(node, rt);
  });
}
