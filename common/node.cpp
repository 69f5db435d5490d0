#include "common/node.hpp"

#include <unistd.h>

#include <iostream>

#include "common/channels.hpp"

namespace tether {

NodeContext::NodeContext(Bus& bus, const Clock& clock, std::string service, std::string instance, int32_t pid,
                         NodeOptions options)
    : bus_(bus),
      clock_(clock),
      service_(std::move(service)),
      instance_(std::move(instance)),
      pid_(pid),
      options_(options),
      clocks_(std::string(host_of_instance(instance_))),
      seal_(options_.keys, instance_, options_.seal_epoch, options_.seal_max_age_us, options_.sealing) {
  seal_.set_clocks(&clocks_);
}

NodeContext::~NodeContext() {
  for (auto* s : subscriptions_) bus_.unsubscribe(s);
}

NodeContext::TimerId NodeContext::add_timer(std::string name, Micros period_us, std::function<void(Micros)> fn, Micros phase_us) {
  if (period_us <= 0) throw std::invalid_argument("timer '" + name + "' needs a positive period");
  // next_us holds the phase until start() turns it into an absolute deadline.
  timers_.push_back(Timer{std::move(name), period_us, phase_us, std::move(fn)});
  return timers_.size() - 1;
}

void NodeContext::restart_timer(TimerId id, Micros delay_us) {
  Timer& t = timers_.at(id);
  if (!node_) return;  // before start(): the first deadline is still to be set from the phase
  t.next_us = clock_.now_us() + (delay_us > 0 ? delay_us : t.period_us);
}

void NodeContext::start(Micros start_us, Node& node) {
  node_ = &node;
  if (options_.heartbeat_period_us > 0) {
    add_timer("heartbeat", options_.heartbeat_period_us, [this](Micros now) {
      const Health h = node_->health();
      publish_heartbeat(now, h.status, h.text);
    });
  }
  if (options_.keys && !options_.keys->path().empty()) {
    // Rotation without a restart: tether-keys rotate rewrites the file; everyone follows within
    // a second (and a receiver that meets an unknown key id looks at once).
    // (A receiver that met the new id first has re-read the file already: compare what is in use.)
    add_timer("keys", kMicrosPerSecond,
              [this, sealing = options_.keys->current().id, held = options_.keys->keys().size()](Micros) mutable {
                if (auto err = options_.keys->reload_if_changed()) {
                  counters_.add("keys.reload_refused");
                  log(*err);
                }
                const Keyring& k = *options_.keys;
                if (k.current().id == sealing && k.keys().size() == held) return;
                sealing = k.current().id;
                held = k.keys().size();
                counters_.add("keys.reloaded");
                log("bus keys reloaded: sealing with key id " + std::to_string(sealing) + ", accepting " + std::to_string(held) +
                    " key" + (held == 1 ? "" : "s"));
              });
  }
  // Every node reads the other hosts' clocks (a handful of messages a second; none on one host).
  if ((seal_.has_key() || !options_.sealing) && !clocks_from_raw_) {
    subscribe<clock_offset_t>(channel::kClock, [this](const clock_offset_t& m, const ReceiveInfo& i) {
      std::string why;
      if (!clocks_.on_offset(m, i.now_us, &why)) count_reject(channel::kClock, Reason{"clock_refused", why});
    });
  }
  for (auto& t : timers_) t.next_us = start_us + t.next_us;
}

void NodeContext::publish_raw(const std::string& channel, const void* data, size_t size) {
  const auto [wire, wire_size] = seal_.wire(channel, static_cast<const uint8_t*>(data), size, clock_.now_us());
  publish_wire(channel, wire, wire_size);
}

void NodeContext::publish_wire(const std::string& channel, const void* data, size_t size) {
  tx_key_.assign("tx.").append(channel);
  if (bus_.publish(channel, data, static_cast<unsigned>(size)) != 0) tx_key_.append(".failed");
  counters_.add(tx_key_);
}

Check NodeContext::open(const std::string& channel, const void* data, size_t size, const uint8_t*& payload, size_t& payload_size,
                        std::string_view* sender) {
  return seal_.open(channel, static_cast<const uint8_t*>(data), size, clock_.now_us(), payload, payload_size, sender);
}

void NodeContext::on_clock_payload(const uint8_t* payload, size_t size) {
  clock_offset_t m;
  if (auto r = decode_plain_and_validate(payload, size, m)) return count_reject(channel::kClock, *r);
  std::string why;
  if (!clocks_.on_offset(m, clock_.now_us(), &why)) count_reject(channel::kClock, Reason{"clock_refused", why});
}

void NodeContext::publish_heartbeat(Micros now_us, int8_t status, const std::string& text) {
  heartbeat_t hb{};
  hb.seq = heartbeat_seq_++;
  hb.utime = now_us;
  hb.service = service_;
  hb.instance = instance_;
  hb.pid = pid_;
  hb.status = status;
  hb.status_text = text;
  for (const auto& [name, value] : counters_.all()) {
    hb.counter_names.push_back(name);
    hb.counter_values.push_back(value);
  }
  hb.num_counters = static_cast<int16_t>(hb.counter_names.size());
  publish(channel::kHeartbeat, hb);
}

void NodeContext::count_reject(const std::string& channel, const Reason& reason) {
  const std::string key = "rx." + channel + "." + reason.code;
  counters_.add(key);
  const int64_t n = counters_.get(key);
  // First occurrence of each reason, then every power of ten: visible, never a flood.
  bool power_of_ten = true;
  for (int64_t v = n; v > 1; v /= 10)
    if (v % 10) power_of_ten = false;
  if (options_.log_rejects && power_of_ten)
    log("rejected " + channel + " (" + reason.code + ", " + std::to_string(n) + " so far): " + reason.text);
  if (reject_hook_) reject_hook_(channel, reason);
}

void NodeContext::request_stop(int exit_code, std::string reason) {
  if (stop_requested_) return;
  stop_requested_ = true;
  exit_code_ = exit_code;
  stop_reason_ = std::move(reason);
}

void NodeContext::log(const std::string& line) const {
  std::cerr << "tether-" << service_ << ": " << line << std::endl;
}

std::string process_instance_name(const std::string& service, Micros start_us) {
  return service + "@" + this_host() + ":" + std::to_string(getpid()) + ":" + std::to_string(start_us);
}

}  // namespace tether
