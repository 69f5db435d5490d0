// tether-bench-retarget: the hand retargeter against a naive joint copy, on the synthetic pose
// suite (open, fist, pinch, tripod, point, lateral) for three human hand sizes, plus the jerk of
// both through smooth transitions and the optimizer's solve time per frame.
//
// Every number is measured with the same feature functions the node publishes
// (services/retarget/hand_features): fingertip error, pinch-distance error (on a pinch pose: the
// fingers that pinch; otherwise all three), joint-limit violations and self-collisions (FCL
// penetration between checked link pairs). Static poses are solved the way a session reaches
// them: from the open hand, through a 0.8 s transition at 90 Hz, then 0.3 s held.
#include <CLI/CLI.hpp>

#include <chrono>
#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>
#include <tuple>

#include "common/hand/hand_model.hpp"
#include "common/stats.hpp"
#include "services/retarget/hand_features.hpp"
#include "services/retarget/retargeter.hpp"
#include "sim/operator/hand_poses.hpp"
#include "sim/render/offscreen_renderer.hpp"
#include "common/data_dir.hpp"

#include <mujoco/mujoco.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

using namespace tether;

namespace {

constexpr double kRateHz = 90;

struct Observed {
  HandTargets targets;
  HumanHandAngles estimated;  // joint angles read back from the keypoints (the copy's input)
};

Observed observe(const HandModel& hand, const HumanHand& human, const HumanHandAngles& a, double noise_m, std::mt19937_64& rng) {
  // The tracker sees the hand somewhere in its own frame: exercise the palm-frame reconstruction.
  Eigen::Isometry3d device_from_palm = Eigen::Isometry3d::Identity();
  device_from_palm.linear() = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  device_from_palm.translation() = Eigen::Vector3d(0.1, -0.2, 0.4);
  HandTrackerModel tm;
  tm.noise_m = noise_m;
  const TrackedHand t = track_hand(human, a, device_from_palm, tm, 0, rng);
  const HumanHandObservation o = observe_hand(t.keypoints, t.confidence.data(), 0.5f);
  return {hand_targets(hand, o), estimate_hand_angles(o.palm_keypoints)};
}

struct Row {
  double tip_mm = 0, pinch_mm = 0;
  int limits = 0, collisions = 0;
};

Row row_of(const HandModel& hand, const HandErrors& e, const HandPose& pose) {
  Row r;
  for (double t : e.tip_m) r.tip_mm += 1e3 * t / e.tip_m.size();
  std::vector<int> pf;
  for (size_t f = 0; f < hand.fingers().size(); ++f) {
    const std::string& n = hand.fingers()[f].name;
    if (n == "thumb") continue;
    const int human = n == "index" ? 1 : n == "middle" ? 2 : 3;
    if (pose.pinch_fingers.empty() ||
        std::find(pose.pinch_fingers.begin(), pose.pinch_fingers.end(), human) != pose.pinch_fingers.end())
      pf.push_back(static_cast<int>(f));
  }
  for (int f : pf) r.pinch_mm += 1e3 * e.pinch_m[f] / pf.size();
  r.limits = e.limit_violations;
  r.collisions = e.self_collisions;
  return r;
}

// RMS and max of the joints' third derivative over a trajectory sampled at kRateHz [rad/s^3].
std::pair<double, double> jerk(const std::vector<Eigen::VectorXd>& q) {
  double sum = 0, mx = 0;
  size_t n = 0;
  const double k = kRateHz * kRateHz * kRateHz;
  for (size_t i = 3; i < q.size(); ++i) {
    const Eigen::VectorXd j = (q[i] - 3 * q[i - 1] + 3 * q[i - 2] - q[i - 3]) * k;
    sum += j.squaredNorm() / j.size();
    mx = std::max(mx, j.cwiseAbs().maxCoeff());
    ++n;
  }
  return {std::sqrt(sum / std::max<size_t>(n, 1)), mx};
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app("Hand retargeting: task-space optimizer vs joint copy on the pose suite, three hand sizes; jerk; solve time.",
               "tether-bench-retarget");
  std::string hand_path = tether::data_dir() + "/sim/models/hand16/hand16.toml";
  std::string json_path;
  double noise_mm = 1.0;
  app.add_option("--hand", hand_path, "the robot hand's TOML");
  app.add_option("--noise-mm", noise_mm, "tracker keypoint noise for the jerk and timing runs [mm, 1 sigma]");
  std::string config_path, render_path;
  app.add_option("--render", render_path, "draw the medium hand's poses, optimizer beside joint copy (clamped), into this PNG");
  app.add_option("--json", json_path, "write the figures here");
  app.add_option("--config", config_path, "a TOML whose [retarget] weights to measure (default: the built-in defaults)");
  CLI11_PARSE(app, argc, argv);
  RetargetConfig rcfg;
  try {
    Config cfg = config_path.empty() ? Config() : Config::load_file(config_path);
    rcfg = RetargetConfig::from(cfg);
    cfg.accept_subtree("hand");
    cfg.finish();
  } catch (const std::exception& e) {
    std::fprintf(stderr, "tether-bench-retarget: %s\n", e.what());
    return 2;
  }

  const HandModel hand = HandModel::load(hand_path);
  nlohmann::json out;
  out["hand"] = hand.name();
  out["joints"] = hand.num_joints();
  out["variables"] = hand.num_variables();
  out["checked_pairs"] = hand.self_pairs().size();
  std::printf("hand %s: %d joints (%d independent), %zu checked link pairs\n\n", hand.name().c_str(), hand.num_joints(),
              hand.num_variables(), hand.self_pairs().size());
  std::printf("%-7s %-8s | %-34s | %-34s | %-34s\n", "size", "pose", "optimizer  tip/pinch mm  lim  col",
              "joint copy  tip/pinch mm  lim  col", "copy+clamp  tip/pinch mm  lim  col");

  std::vector<std::tuple<std::string, Eigen::VectorXd, Eigen::VectorXd>> medium_poses;  // for --render
  StreamingStats solve_us;
  std::vector<double> evals;
  bool pinch_better_everywhere = true;
  int opt_limits = 0, opt_collisions = 0;
  for (const HumanHandSize& size : {HumanHandSize::small(), HumanHandSize::medium(), HumanHandSize::large()}) {
    const HumanHand human(size);
    const auto suite = hand_pose_suite(human);
    std::mt19937_64 rng(7);
    for (const HandPose& pose : suite) {
      // Optimizer: from the open hand, through the transition, then held.
      Retargeter rt(hand, rcfg);
      const HandPose& open = find_pose(suite, "open");
      RetargetResult res;
      const int move = static_cast<int>(0.8 * kRateHz), hold = static_cast<int>(0.3 * kRateHz);
      for (int i = 0; i <= move + hold; ++i) {
        const HumanHandAngles a = blend_angles(open.angles, pose.angles, static_cast<double>(i) / move);
        res = rt.solve(observe(hand, human, a, 0, rng).targets, {});
      }
      const Observed obs = observe(hand, human, pose.angles, 0, rng);
      const Row ro = row_of(hand, hand_errors(hand, res.joints, obs.targets), pose);
      const Row rc = row_of(hand, hand_errors(hand, joint_copy(hand, obs.estimated, false), obs.targets), pose);
      const Row rk = row_of(hand, hand_errors(hand, joint_copy(hand, obs.estimated, true), obs.targets), pose);
      std::printf("%-7s %-8s | %10.1f %6.1f %11d %4d | %11.1f %6.1f %10d %4d | %11.1f %6.1f %10d %4d\n", size.name.c_str(),
                  pose.name.c_str(), ro.tip_mm, ro.pinch_mm, ro.limits, ro.collisions, rc.tip_mm, rc.pinch_mm, rc.limits,
                  rc.collisions, rk.tip_mm, rk.pinch_mm, rk.limits, rk.collisions);
      opt_limits += ro.limits;
      opt_collisions += ro.collisions;
      if (size.name == "medium") medium_poses.emplace_back(pose.name, res.joints, joint_copy(hand, obs.estimated, true));
      if (!pose.pinch_fingers.empty() && !(ro.pinch_mm < rc.pinch_mm && ro.pinch_mm < rk.pinch_mm))
        pinch_better_everywhere = false;
      auto cell = [](const Row& r) {
        return nlohmann::json{
            {"tip_mm", r.tip_mm}, {"pinch_mm", r.pinch_mm}, {"limit_violations", r.limits}, {"self_collisions", r.collisions}};
      };
      out["poses"].push_back({{"size", size.name},
                              {"pose", pose.name},
                              {"pinch_pose", !pose.pinch_fingers.empty()},
                              {"optimizer", cell(ro)},
                              {"joint_copy", cell(rc)},
                              {"joint_copy_clamped", cell(rk)}});
    }

    // Transitions: jerk of both, and the optimizer's time per frame.
    HandMotion motion;
    const int frames = static_cast<int>(motion.duration_s() * kRateHz);
    for (double noise : {0.0, noise_mm * 1e-3}) {
      Retargeter rt(hand, rcfg);
      std::vector<Eigen::VectorXd> qo, qc;
      int violations = 0, collisions = 0;
      double tip_sum_o = 0, tip_sum_c = 0;
      for (int i = 0; i < frames; ++i) {
        const Observed obs = observe(hand, human, motion.at(suite, i / kRateHz), noise, rng);
        const auto t0 = std::chrono::steady_clock::now();
        const RetargetResult r = rt.solve(obs.targets, {});
        const double us = std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count();
        if (noise > 0) {
          solve_us.add(us);
          evals.push_back(r.evaluations);
        }
        const HandErrors e = hand_errors(hand, r.joints, obs.targets);
        const HandErrors ec = hand_errors(hand, joint_copy(hand, obs.estimated, true), obs.targets);
        for (size_t f = 0; f < e.tip_m.size(); ++f) {
          tip_sum_o += 1e3 * e.tip_m[f] / (e.tip_m.size() * frames);
          tip_sum_c += 1e3 * ec.tip_m[f] / (e.tip_m.size() * frames);
        }
        violations += e.limit_violations;
        collisions += e.self_collisions;
        qo.push_back(r.joints);
        qc.push_back(joint_copy(hand, obs.estimated, true));
      }
      const auto [jo, jo_max] = jerk(qo);
      const auto [jc, jc_max] = jerk(qc);
      std::printf(
          "%-7s %-8s | tip %4.1f mm, jerk rms %6.0f max %7.0f, %d lim %d col | copy+clamp: tip %4.1f mm, jerk rms %6.0f max "
          "%7.0f\n",
          size.name.c_str(), noise > 0 ? "moving*" : "moving", tip_sum_o, jo, jo_max, violations, collisions, tip_sum_c, jc,
          jc_max);
      opt_limits += violations;
      opt_collisions += collisions;
      out["transitions"].push_back({{"size", size.name},
                                    {"noise_mm", noise * 1e3},
                                    {"frames", frames},
                                    {"optimizer",
                                     {{"tip_mm", tip_sum_o},
                                      {"jerk_rms", jo},
                                      {"jerk_max", jo_max},
                                      {"limit_violations", violations},
                                      {"self_collisions", collisions}}},
                                    {"joint_copy_clamped", {{"tip_mm", tip_sum_c}, {"jerk_rms", jc}, {"jerk_max", jc_max}}}});
    }
  }
  std::sort(evals.begin(), evals.end());
  std::printf(
      "\nmoving = the transitions open-fist-open-pinch-open-tripod-point-lateral-open (%d frames at 90 Hz), moving* = the same "
      "with %.1f mm\n"
      "tracker noise; tip is the mean fingertip error over them, jerk in rad/s^3 over all joints. Pinch error on a pinch pose: "
      "the\n"
      "pinching fingers; otherwise all three. lim = joint-limit violations, col = self-collisions (FCL penetration).\n",
      static_cast<int>(HandMotion{}.duration_s() * kRateHz), noise_mm);
  std::printf(
      "solve time per frame (optimizer, moving with noise, %zu frames): median %.0f us, p99 %.0f us, max %.0f us; "
      "evaluations median %.0f\n",
      solve_us.count(), solve_us.p50(), solve_us.quantile(0.99), solve_us.max(), evals.empty() ? 0.0 : evals[evals.size() / 2]);
  std::printf("optimizer: %d limit violations, %d self-collisions; lower pinch error than both copies on every pinch pose: %s\n",
              opt_limits, opt_collisions, pinch_better_everywhere ? "yes" : "NO");
  out["solve_time"] = {{"frames", solve_us.count()},
                       {"p50_us", solve_us.p50()},
                       {"p99_us", solve_us.quantile(0.99)},
                       {"max_us", solve_us.max()},
                       {"evaluations_p50", evals.empty() ? 0.0 : evals[evals.size() / 2]}};
  out["optimizer_limit_violations"] = opt_limits;
  out["optimizer_self_collisions"] = opt_collisions;
  out["pinch_better_on_every_pinch_pose"] = pinch_better_everywhere;
  if (!json_path.empty()) std::ofstream(json_path) << out.dump(2) << "\n";
  if (!render_path.empty()) {
    // Each pose twice, from the palm side: the optimizer's target, then the clamped joint copy.
    char err[1000] = "";
    const std::string xml = tether::data_dir() + "/sim/models/hand16/hand16.xml";
    mjModel* m = mj_loadXML(xml.c_str(), nullptr, err, sizeof err);
    if (!m) {
      std::fprintf(stderr, "tether-bench-retarget: %s: %s\n", xml.c_str(), err);
      return 2;
    }
    mjData* d = mj_makeData(m);
    OffscreenRenderer renderer(m, 320, 240);
    cv::Mat page(240 * static_cast<int>(medium_poses.size()), 640, CV_8UC3);
    int row = 0;
    for (const auto& [name, q_opt, q_copy] : medium_poses) {
      int col = 0;
      for (const Eigen::VectorXd* q : {&q_opt, &q_copy}) {
        for (int j = 0; j < hand.num_joints(); ++j)
          d->qpos[m->jnt_qposadr[mj_name2id(m, mjOBJ_JOINT, hand.joint_limits()[j].name.c_str())]] = (*q)[j];
        mj_forward(m, d);
        RenderedImage img;
        renderer.render(m, d, "front", img);
        cv::Mat tile(img.height, img.width, CV_8UC3, img.rgb.data());
        cv::Mat bgr;
        cv::cvtColor(tile, bgr, cv::COLOR_RGB2BGR);
        const std::string label = name + (col == 0 ? ": optimizer" : ": joint copy (clamped)");
        cv::putText(bgr, label, {8, 22}, cv::FONT_HERSHEY_SIMPLEX, 0.55, {255, 255, 255}, 1, cv::LINE_AA);
        bgr.copyTo(page(cv::Rect(320 * col, 240 * row, 320, 240)));
        ++col;
      }
      ++row;
    }
    mj_deleteData(d);
    mj_deleteModel(m);
    if (!cv::imwrite(render_path, page)) {
      std::fprintf(stderr, "tether-bench-retarget: cannot write %s\n", render_path.c_str());
      return 2;
    }
    std::printf("wrote %s\n", render_path.c_str());
  }
  return 0;
}
