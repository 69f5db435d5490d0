// The decode-and-validate path every subscription goes through: bad payloads are counted by
// reason, reported in the heartbeat and never reach the handler.
#include <gtest/gtest.h>

#include <sys/resource.h>

#include <cmath>
#include <limits>

#include "common/channels.hpp"
#include "common/runtime.hpp"
#include "tests/support/sealed_publisher.hpp"

using namespace tether;

namespace {

device_sample_t good_sample(int64_t seq) {
  device_sample_t s{};
  s.seq = seq;
  s.trace.utime_acquire = 5;
  s.device_id = "d";
  s.pose = identity_pose();
  s.pose_valid = true;
  s.confidence = 1.0f;
  return s;
}

std::vector<uint8_t> encoded(const device_sample_t& s) {
  std::vector<uint8_t> b;
  encode_into(s, b);
  return b;
}

class DeviceSink final : public Node {
 public:
  std::string service_name() const override { return "sink"; }
  void setup(NodeContext& ctx) override {
    ctx.subscribe<device_sample_t>(channel::kDevice,
                                   [this](const device_sample_t& s, const ReceiveInfo&) { seen.push_back(s.seq); });
  }
  std::vector<int64_t> seen;
};

}  // namespace

TEST(DecodeOnly, ReasonsForBadBuffers) {
  device_sample_t out;
  auto b = encoded(good_sample(1));
  EXPECT_FALSE(decode_only(b.data(), b.size(), out));
  EXPECT_EQ(decode_only(b.data(), 4, out)->code, "truncated");
  EXPECT_EQ(decode_only(b.data(), b.size() - 3, out)->code, "truncated");
  b.push_back(0);
  EXPECT_EQ(decode_only(b.data(), b.size(), out)->code, "trailing_bytes");
  target_t t{};
  t.tcp_target = t.tcp_target_raw = identity_pose();
  std::vector<uint8_t> tb;
  encode_into(t, tb);
  EXPECT_EQ(decode_only(tb.data(), tb.size(), out)->code, "wrong_fingerprint");
}

TEST(DecodeOnly, CorruptArrayLengthDoesNotCrash) {
  auto b = encoded(good_sample(1));
  // Layout: hash 8, seq 8, trace 48, device_id (4 + 2), kind 1, pose 56, pose_valid 1, twist 48,
  // twist_valid 1, buttons 4, trigger 4, then num_joints (int16).
  const size_t num_joints_at = 8 + 8 + 48 + 6 + 1 + 56 + 1 + 48 + 1 + 4 + 4;
  device_sample_t out;
  b[num_joints_at] = 0xff;
  b[num_joints_at + 1] = 0xff;  // -1 joints
  auto r = decode_only(b.data(), b.size(), out);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->code, "malformed") << r->text;
  b[num_joints_at] = 0x7f;  // 32767 joints in a buffer far too short
  r = decode_only(b.data(), b.size(), out);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->code, "truncated");
}

namespace {
// Peak resident memory of this process so far [KiB]: a decoder that sizes an array from an
// unchecked length field (and zero-fills it) grows it by the array's size.
long peak_rss_kib() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return u.ru_maxrss;
}
}  // namespace

namespace {

// A crafted image_t.size cannot make a decode allocate more than the payload holds: the length
// is checked against the bytes that follow before the generated decoder runs.
TEST(DecodeOnly, ACraftedImageSizeIsRefusedWithoutAllocatingIt) {
  image_t img{};
  img.camera = "front";
  img.width = 2;
  img.height = 2;
  img.encoding = "jpeg";
  img.data = {0xFF, 0xD8, 1, 2};
  img.size = 4;
  std::vector<uint8_t> b;
  encode_into(img, b);
  // size sits right before the 4 data bytes at the end.
  const size_t size_at = b.size() - 4 - 4;
  b[size_at] = 0x7f;
  b[size_at + 1] = b[size_at + 2] = b[size_at + 3] = 0xff;  // INT32_MAX
  image_t out;
  const long before = peak_rss_kib();
  const auto r = decode_only(b.data(), b.size(), out);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->code, "bad_size") << r->text;
  EXPECT_LT(peak_rss_kib() - before, 64 * 1024) << "the decode grew the process by " << (peak_rss_kib() - before) << " KiB";
  // The honest image still decodes.
  encode_into(img, b);
  EXPECT_FALSE(decode_only(b.data(), b.size(), out));
  EXPECT_EQ(out.data.size(), 4u);
}

}  // namespace

TEST(Validate, DeviceSampleReasons) {
  auto s = good_sample(0);
  EXPECT_FALSE(validate(s));
  s.pose.orientation[0] = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(validate(s)->code, "non_finite");
  s = good_sample(0);
  s.pose.orientation[0] = 0.5;
  EXPECT_EQ(validate(s)->code, "non_unit_quaternion");
  s.pose_valid = false;  // an invalid pose is not inspected: the flag says "do not use"
  EXPECT_FALSE(validate(s));
  s = good_sample(0);
  s.confidence = 1.5f;
  EXPECT_EQ(validate(s)->code, "out_of_range");
  s = good_sample(0);
  s.tracking = 7;
  EXPECT_EQ(validate(s)->code, "bad_enum");
  s = good_sample(-1);
  EXPECT_EQ(validate(s)->code, "negative_seq");
  s = good_sample(0);
  s.num_joints = 1;
  s.joint_position = {std::numeric_limits<double>::infinity()};
  EXPECT_EQ(validate(s)->code, "non_finite");
}

TEST(Validate, CommandAndAuthorityReasons) {
  joint_command_t c{};
  c.owner = "servo";
  c.num_joints = 1;
  c.joint_names = {"j1"};
  c.position = {0.1};
  c.velocity = {0.0};
  c.scale_authority = c.scale_joint_limit = c.scale_velocity = c.scale_singularity = c.scale_collision = 1;
  EXPECT_FALSE(validate(c));
  c.position[0] = std::nan("");
  EXPECT_EQ(validate(c)->code, "non_finite");
  c.position[0] = 1e300;  // finite, but no joint travels that far: rejected on receipt
  EXPECT_EQ(validate(c)->code, "out_of_range");
  joint_target_t jt{};
  jt.num_joints = 1;
  jt.joint_names = {"j1"};
  jt.position = {1e12};
  EXPECT_EQ(validate(jt)->code, "out_of_range");
  jt.position = {0.5};
  EXPECT_FALSE(validate(jt)) << validate(jt)->text;
  c.position[0] = 0;
  c.owner = "";
  EXPECT_EQ(validate(c)->code, "empty");
  authority_t a{};
  a.state = authority_t::STATE_REVOKED;
  a.scale = 0.5;
  EXPECT_EQ(validate(a)->code, "out_of_range");  // revoked must not carry a motion scale
}

TEST(Subscription, BadPayloadsAreCountedByReasonAndNeverDelivered) {
  LockstepOptions opt;
  opt.node.log_rejects = false;
  Lockstep ls(opt);
  DeviceSink sink;
  NodeContext& ctx = ls.add(sink);
  std::vector<heartbeat_t> heartbeats;
  struct HbRec {
    std::vector<heartbeat_t>* out;
    void on(const lcm::ReceiveBuffer* rb, const std::string&) {
      heartbeat_t h;
      if (!decode_only(rb->data, rb->data_size, h)) out->push_back(h);
    }
  } hbrec{&heartbeats};
  ls.bus().subscribe(channel::kHeartbeat, &HbRec::on, &hbrec);
  std::vector<std::string> hooked;
  ctx.on_reject([&](const std::string& channel, const Reason& r) { hooked.push_back(channel + ":" + r.code); });
  ls.run_for(0);  // setup

  tether::testing::SealedPublisher sealed(ls);  // bad payloads from a key holder: the decoder's job
  auto publish = [&](const std::vector<uint8_t>& b) { sealed.publish_raw(channel::kDevice, b); };
  publish(encoded(good_sample(0)));
  auto b = encoded(good_sample(1));
  publish(std::vector<uint8_t>(b.begin(), b.end() - 10));  // truncated
  auto nan = good_sample(2);
  nan.pose.position[1] = std::numeric_limits<double>::quiet_NaN();
  publish(encoded(nan));
  auto nonunit = good_sample(3);
  nonunit.pose.orientation[0] = 0.9;
  nonunit.pose.orientation[1] = 0.9;
  publish(encoded(nonunit));
  publish(encoded(nonunit));
  target_t t{};
  t.tcp_target = t.tcp_target_raw = identity_pose();
  std::vector<uint8_t> tb;
  encode_into(t, tb);
  publish(tb);  // wrong fingerprint
  publish(encoded(good_sample(4)));
  ls.run_for(kDefaultHeartbeatPeriod_us);  // one more heartbeat

  EXPECT_EQ(sink.seen, (std::vector<int64_t>{0, 4}));
  const Counters& c = ctx.counters();
  EXPECT_EQ(c.get("rx.TETHER_DEVICE.ok"), 2);
  EXPECT_EQ(c.get("rx.TETHER_DEVICE.truncated"), 1);
  EXPECT_EQ(c.get("rx.TETHER_DEVICE.non_finite"), 1);
  EXPECT_EQ(c.get("rx.TETHER_DEVICE.non_unit_quaternion"), 2);
  EXPECT_EQ(c.get("rx.TETHER_DEVICE.wrong_fingerprint"), 1);
  EXPECT_EQ(hooked,
            (std::vector<std::string>{"TETHER_DEVICE:truncated", "TETHER_DEVICE:non_finite", "TETHER_DEVICE:non_unit_quaternion",
                                      "TETHER_DEVICE:non_unit_quaternion", "TETHER_DEVICE:wrong_fingerprint"}));

  // The heartbeat carries the same counters.
  ASSERT_FALSE(heartbeats.empty());
  const heartbeat_t& last = heartbeats.back();
  EXPECT_EQ(last.service, "sink");
  std::map<std::string, int64_t> hb;
  for (int i = 0; i < last.num_counters; ++i) hb[last.counter_names[i]] = last.counter_values[i];
  EXPECT_EQ(hb["rx.TETHER_DEVICE.non_unit_quaternion"], 2);
  EXPECT_EQ(hb["rx.TETHER_DEVICE.wrong_fingerprint"], 1);
  EXPECT_EQ(hb["rx.TETHER_DEVICE.ok"], 2);
}

// Queues are bounded by bytes as well as by count, and a payload over its channel's bound is
// refused before the decoder sees it.
TEST(Subscription, AnOversizedPayloadIsRefusedUndecodedAndQueuesAreBoundedByBytes) {
  EXPECT_EQ(queue_capacity_for(channel::kDevice, kDefaultQueueCapacity), kDefaultQueueCapacity);
  EXPECT_EQ(queue_capacity_for(channel::kCameraFront, kDefaultQueueCapacity), 16);  // 64 MiB of 4 MiB frames
  EXPECT_LE(static_cast<size_t>(queue_capacity_for(channel::kCameraFront, 1000)) * max_payload_bytes(channel::kCameraFront),
            kMaxQueueBytes);
  LockstepOptions opt;
  opt.node.log_rejects = false;
  Lockstep ls(opt);
  DeviceSink sink;
  NodeContext& ctx = ls.add(sink);
  ls.run_for(0);
  tether::testing::SealedPublisher sealed(ls);
  auto b = encoded(good_sample(0));
  b.resize(200 * 1024, 0);  // a valid sample followed by 200 KiB
  sealed.publish_raw(channel::kDevice, b);
  sealed.publish_raw(channel::kDevice, encoded(good_sample(1)));
  ls.run_for(1000);
  EXPECT_EQ(ctx.counters().get("rx.TETHER_DEVICE.too_large"), 1);
  EXPECT_EQ(ctx.counters().get("rx.TETHER_DEVICE.trailing_bytes"), 0) << "it was decoded";
  EXPECT_EQ(sink.seen, std::vector<int64_t>{1});
}
