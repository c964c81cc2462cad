#include "sim/channel.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "sim/base/error.h"
#include "sim/sumo_convert.h"

namespace codiff::sim {
namespace {

ChannelConfig Config(const std::string& noise, const std::string& mode, double st, double sr) {
  ChannelConfig c;
  c.noise = noise;
  c.mode = mode;
  c.sigma_t = st;
  c.sigma_r = sr;
  return c;
}

struct Moments {
  double sd_x, sd_y, sd_yaw_deg, mean_x;
};

// Empirical moments of the pose noise over `n` draws (ticks for per_frame, agents for fixed_bias).
Moments Measure(const Channel& channel, bool over_agents, int n) {
  double sx = 0, sxx = 0, syy = 0, saa = 0;
  for (int i = 0; i < n; ++i) {
    PlanarPose truth;
    truth.position = {10, 20, 1.9};
    truth.yaw = 0.3;
    const PlanarPose noisy =
        over_agents ? channel.Noisy(truth, i + 1, 7, false) : channel.Noisy(truth, 2, i, false);
    const double dx = noisy.position.x() - 10, dy = noisy.position.y() - 20;
    const double da = (noisy.yaw - 0.3) * 180.0 / M_PI;
    sx += dx;
    sxx += dx * dx;
    syy += dy * dy;
    saa += da * da;
  }
  return {std::sqrt(sxx / n), std::sqrt(syy / n), std::sqrt(saa / n), sx / n};
}

TEST(Channel, GaussianPerFrameMatchesSigmaWithinFivePercent) {
  const Channel channel(Config("gaussian", "per_frame", 0.4, 0.6));
  const Moments m = Measure(channel, false, 10000);
  EXPECT_NEAR(m.sd_x, 0.4, 0.05 * 0.4);
  EXPECT_NEAR(m.sd_y, 0.4, 0.05 * 0.4);
  EXPECT_NEAR(m.sd_yaw_deg, 0.6, 0.05 * 0.6);
  EXPECT_NEAR(m.mean_x, 0.0, 4 * 0.4 / 100);
}

TEST(Channel, LaplaceScaleGivesSdOfBTimesRootTwo) {
  const Channel channel(Config("laplace", "per_frame", 0.2, 0.2));
  const Moments m = Measure(channel, false, 10000);
  EXPECT_NEAR(m.sd_x, 0.2 * std::sqrt(2.0), 0.05 * 0.2 * std::sqrt(2.0));
  EXPECT_NEAR(m.sd_yaw_deg, 0.2 * std::sqrt(2.0), 0.05 * 0.2 * std::sqrt(2.0));
}

TEST(Channel, FixedBiasIsConstantPerAgentSpreadAcrossAgentsAndSparesTheEgo) {
  const Channel channel(Config("gaussian", "fixed_bias", 0.3, 0.3));
  PlanarPose truth;
  truth.position = {1, 2, 3};
  const PlanarPose a = channel.Noisy(truth, 1, 0, false);
  const PlanarPose b = channel.Noisy(truth, 1, 500, false);
  EXPECT_EQ(a.position, b.position);
  EXPECT_NE(a.position.z(), 3.0);  // OpenCOOD perturbs z too
  EXPECT_EQ(channel.Noisy(truth, 0, 5, true).position, truth.position);
  const Moments m = Measure(channel, true, 10000);
  EXPECT_NEAR(m.sd_x, 0.3, 0.05 * 0.3);
  EXPECT_NEAR(m.sd_yaw_deg, 0.3, 0.05 * 0.3);
  // per_frame noises the ego too (CoAlign's protocol).
  const Channel coalign(Config("gaussian", "per_frame", 0.3, 0.3));
  EXPECT_NE(coalign.Noisy(truth, 0, 5, true).position, truth.position);
}

TEST(Channel, DelayIndexing) {
  ChannelConfig c;
  c.delay = "fixed";
  c.delay_ms = 250;
  EXPECT_EQ(Channel(c).DelayFrames(1, 0, 10), 2);  // ms // 100
  c.delay_ms = 300;
  EXPECT_EQ(Channel(c).DelayFrames(1, 0, 10), 3);
  c.delay = "uniform";
  c.delay_ms = 400;
  const Channel uniform(c);
  int seen[5] = {};
  for (int t = 0; t < 4000; ++t) ++seen[uniform.DelayFrames(1, 0, t)];
  for (int k = 0; k < 4; ++k) EXPECT_NEAR(seen[k], 1000, 150) << k;  // U(0, 400 ms) -> 0..3
  EXPECT_EQ(seen[4], 0);
  c.delay = "binomial";
  const Channel binomial(c);
  double mean = 0;
  for (int t = 0; t < 4000; ++t) mean += binomial.DelayFrames(1, 0, t);
  EXPECT_NEAR(mean / 4000, 10 * 0.3, 0.1);  // sd of the mean: sqrt(2.1 / 4000) ~ 0.023
  EXPECT_EQ(binomial.MaxDelayFrames(), 10);

  // Send() takes the sender's pose of tick t - k.
  c.delay = "fixed";
  c.delay_ms = 200;
  const Channel fixed(c);
  PlanarPose poses[20];
  for (int i = 0; i < 20; ++i) poses[i].position.x() = i;
  const Transmission t =
      fixed.Send(1, 0, 15, 10.0, [&](std::int64_t tick) { return &poses[tick]; });
  ASSERT_TRUE(t.delivered);
  EXPECT_EQ(t.delay_frames, 2);
  EXPECT_EQ(t.true_pose.position.x(), 13.0);
  const Transmission early = fixed.Send(
      1, 0, 1, 10.0, [&](std::int64_t tick) { return tick < 0 ? nullptr : &poses[tick]; });
  EXPECT_FALSE(early.delivered);
  EXPECT_EQ(early.reason, "no data that old yet");
}

TEST(Channel, LossAndRange) {
  ChannelConfig c;
  c.loss = 0.25;
  c.range = 70;
  const Channel channel(c);
  PlanarPose pose;
  int lost = 0;
  for (int t = 0; t < 4000; ++t) {
    lost += channel.Send(1, 0, t, 10.0, [&](std::int64_t) { return &pose; }).delivered ? 0 : 1;
  }
  EXPECT_NEAR(lost, 1000, 110);  // binomial sd ~ 27
  EXPECT_EQ(channel.Send(1, 0, 3, 70.5, [&](std::int64_t) { return &pose; }).reason,
            "out of range");
}

// A channel whose agent 1 (and the ego, 0, which must stay honest) follows `attacker`.
ChannelConfig WithAttacker(AttackerConfig attacker) {
  ChannelConfig c;
  attacker.agents = {1, 0};
  c.attackers = {attacker};
  return c;
}

TEST(ChannelAttackers, PoseOffsetIsExactlyTheStatedOffsetForTheAttackerOnly) {
  AttackerConfig a;
  a.kind = AttackKind::kPoseOffset;
  for (const double metres : {5.0, 3000.0}) {
    a.offset_m = metres;
    const Channel channel(WithAttacker(a));
    PlanarPose pose;
    pose.position = {100, -20, 1.9};
    pose.yaw = 3.1;
    const auto at = [&](std::int64_t) { return &pose; };
    for (std::int64_t tick = 0; tick < 3; ++tick) {
      const Transmission t = channel.Send(1, 0, tick, 10.0, at);
      ASSERT_TRUE(t.delivered);
      EXPECT_EQ(t.attack, AttackKind::kPoseOffset);
      EXPECT_EQ(t.true_pose.position, pose.position);
      EXPECT_NEAR((t.noisy_pose.position - pose.position).head<2>().norm(), metres, 1e-9 * metres);
      EXPECT_EQ(t.noisy_pose.position.z(), pose.position.z());
      EXPECT_NEAR(WrapAngle(t.noisy_pose.yaw - pose.yaw), 5.0 * M_PI / 180.0, 1e-12);
      EXPECT_EQ(t.noisy_pose.position, channel.Send(1, 0, 7, 10.0, at).noisy_pose.position)
          << "the same lie every message";
    }
    const Transmission honest = channel.Send(2, 0, 1, 10.0, at);
    EXPECT_FALSE(honest.attack.has_value());
    EXPECT_EQ(honest.attacker, -1);
    EXPECT_EQ(honest.noisy_pose.position, pose.position);
    const Transmission ego = channel.Send(0, 0, 1, 0.0, at);
    EXPECT_FALSE(ego.attack.has_value());
    EXPECT_EQ(ego.noisy_pose.position, pose.position);
  }
}

TEST(ChannelAttackers, ReplayResendsTheOldPoseWithTheChosenStamp) {
  AttackerConfig a;
  a.kind = AttackKind::kReplay;
  a.age_ms = 500;
  ChannelConfig c = WithAttacker(a);
  c.sigma_t = 0.3;
  c.sigma_r = 0.3;
  PlanarPose poses[20];
  for (int i = 0; i < 20; ++i) poses[i].position.x() = i;
  const auto at = [&](std::int64_t tick) { return tick < 0 ? nullptr : &poses[tick]; };
  for (const std::string stamp : {"current", "old"}) {
    c.attackers[0].stamp = stamp;
    const Channel channel(c);
    EXPECT_EQ(channel.MaxAgeFrames(), 5);
    const Transmission t = channel.Send(1, 0, 15, 10.0, at);
    ASSERT_TRUE(t.delivered);
    EXPECT_EQ(t.attack, AttackKind::kReplay);
    EXPECT_EQ(t.delay_frames, 5);
    EXPECT_EQ(t.true_pose.position.x(), 10.0);
    // Exactly what the agent, honest, reported at tick 10, noise included.
    ChannelConfig honest = c;
    honest.attackers.clear();
    const Transmission then = Channel(honest).Send(1, 0, 10, 10.0, at);
    EXPECT_EQ(t.noisy_pose.position, then.noisy_pose.position);
    EXPECT_EQ(t.noisy_pose.yaw, then.noisy_pose.yaw);
    EXPECT_NE(t.noisy_pose.position.x(), 10.0);  // the noise is there
    EXPECT_EQ(then.stamp, 10);
    EXPECT_EQ(t.stamp, stamp == "old" ? 10 : 15);
    // Before data that old exists the agent sends honestly.
    const Transmission early = channel.Send(1, 0, 3, 10.0, at);
    ASSERT_TRUE(early.delivered);
    EXPECT_FALSE(early.attack.has_value());
    EXPECT_EQ(early.stamp, 3);
    EXPECT_EQ(early.true_pose.position.x(), 3.0);
  }
}

TEST(ChannelAttackers, NonFinitePoseAndContentAttacksAreMarked) {
  AttackerConfig a;
  a.kind = AttackKind::kNonFinite;
  PlanarPose pose;
  const auto at = [&](std::int64_t) { return &pose; };
  for (const std::string value : {"nan", "inf"}) {
    a.value = value;
    const Transmission t = Channel(WithAttacker(a)).Send(1, 0, 4, 10.0, at);
    EXPECT_EQ(t.attack, AttackKind::kNonFinite);
    EXPECT_FALSE(std::isfinite(t.noisy_pose.position.x()));
    EXPECT_FALSE(std::isfinite(t.noisy_pose.yaw));
    EXPECT_EQ(std::isnan(t.noisy_pose.yaw), value == "nan");
  }
  a.field = "boxes";  // content: applied by the receiving pipeline, the pose stays finite
  const Transmission boxes = Channel(WithAttacker(a)).Send(1, 0, 4, 10.0, at);
  EXPECT_EQ(boxes.attack, AttackKind::kNonFinite);
  EXPECT_TRUE(boxes.noisy_pose.position.allFinite());
  a.kind = AttackKind::kGhost;
  EXPECT_EQ(Channel(WithAttacker(a)).Send(1, 0, 4, 10.0, at).attack, AttackKind::kGhost);
}

TEST(ChannelAttackers, AFractionPicksAgentsOncePerRunFromTheSeed) {
  ChannelConfig c;
  AttackerConfig a;
  a.kind = AttackKind::kGhost;
  a.fraction = 0.3;
  c.attackers = {a};
  const Channel channel(c);
  int attackers = 0;
  for (int agent = 1; agent <= 2000; ++agent) {
    const int index = channel.AttackerOf(agent);
    EXPECT_EQ(index, channel.AttackerOf(agent));  // the same answer every time
    attackers += index == 0 ? 1 : 0;
  }
  EXPECT_NEAR(attackers, 600, 4 * std::sqrt(2000 * 0.3 * 0.7));
  c.seed = 304;
  int same = 0;
  for (int agent = 1; agent <= 2000; ++agent) {
    same += Channel(c).AttackerOf(agent) == channel.AttackerOf(agent) ? 1 : 0;
  }
  EXPECT_LT(same, 1900);  // another seed picks other agents
}

TEST(Channel, NegativeSigmaIsAnError) {
  ChannelConfig c;
  c.sigma_t = -0.1;
  try {
    Channel channel(c);
    FAIL();
  } catch (const Error& e) {
    EXPECT_STREQ(e.what(), "<channel>: 'channel.sigma_t': expected a value >= 0, got -0.1");
  }
}

// The link model (ChannelConfig::link_mbps): a message's age is its delay plus its time on the
// air, in whole frames; a sender sends one message at a time, every ceil(air / frame) frames.
ChannelConfig LinkConfig(double delay_ms, double mbps) {
  ChannelConfig c;
  c.delay = delay_ms > 0 ? "fixed" : "none";
  c.delay_ms = delay_ms;
  c.link_mbps = mbps;
  return c;
}

PlanarPose kTrack[64];
const PlanarPose* TrackAt(std::int64_t tick) {
  if (tick < 0 || tick >= 64) return nullptr;
  kTrack[tick].position.x() = static_cast<double>(tick);
  return &kTrack[tick];
}

TEST(ChannelLink, AgeIsDelayPlusTimeOnTheAirEveryPeriod) {
  // 1.5 Mbit at 10 Mbit/s: 150 ms on the air, so a message is floor((100 + 150) / 100) = 2
  // frames old when it arrives, and the sender sends every ceil(150 / 100) = 2 frames.
  const Channel channel(LinkConfig(100, 10));
  MessageSize size;
  size.max_bits = 1.5e6;
  EXPECT_DOUBLE_EQ(channel.TransmitMs(1.5e6), 150.0);
  EXPECT_EQ(channel.LinkPeriodFrames(1.5e6), 2);
  EXPECT_EQ(channel.MaxDelayFrames(1.5e6), 3);  // 2, and up to a period's wait
  EXPECT_EQ(channel.MaxAgeFrames(1.5e6), 3);
  std::int64_t last_stamp = -1;
  for (std::int64_t t = 10; t < 30; ++t) {
    const Transmission m = channel.Send(1, 0, t, 10.0, TrackAt, size);
    ASSERT_TRUE(m.delivered) << t;
    EXPECT_GE(m.delay_frames, 2) << t;
    EXPECT_LE(m.delay_frames, 3) << t;
    EXPECT_EQ(m.stamp, t - m.delay_frames);
    EXPECT_EQ(m.true_pose.position.x(), static_cast<double>(m.stamp));
    EXPECT_DOUBLE_EQ(m.transmit_ms, 150.0);
    // The data ticks sent are every other one: a stamp changes by 0 or 2 from tick to tick;
    // a stamp seen before is a message the ego holds since it arrived (2 frames old).
    if (last_stamp >= 0) {
      EXPECT_TRUE(m.stamp == last_stamp || m.stamp == last_stamp + 2) << t;
      EXPECT_EQ(m.held, m.stamp == last_stamp) << t;
    }
    EXPECT_EQ(m.held, m.delay_frames == 3) << t;
    last_stamp = m.stamp;
  }
  // Before the first message can have arrived, nothing has.
  const Transmission first = channel.Send(1, 0, 1, 10.0, TrackAt, size);
  EXPECT_FALSE(first.delivered);
  EXPECT_EQ(first.reason, "no message arrived yet");
}

TEST(ChannelLink, SmallMessagesAndNoLinkKeepTheDelay) {
  // 50 boxes of 352 bits at 10 Mbit/s: 1.76 ms on the air, under a frame: the delay's 1 frame.
  const Channel link(LinkConfig(100, 10));
  const Channel none(LinkConfig(100, 0));
  MessageSize boxes;
  boxes.max_bits = 100 * 352;
  boxes.bits_at = [](std::int64_t) { return 50.0 * 352; };
  EXPECT_EQ(link.LinkPeriodFrames(boxes.max_bits), 1);
  for (std::int64_t t = 5; t < 10; ++t) {
    const Transmission a = link.Send(2, 0, t, 10.0, TrackAt, boxes);
    const Transmission b = none.Send(2, 0, t, 10.0, TrackAt, boxes);
    EXPECT_EQ(a.delay_frames, 1);
    EXPECT_EQ(b.delay_frames, 1);
    EXPECT_EQ(a.noisy_pose.position, b.noisy_pose.position);
    EXPECT_NEAR(a.transmit_ms, 1.76, 1e-12);
    EXPECT_EQ(b.transmit_ms, 0.0);  // no link model: no time on the air
  }
  EXPECT_EQ(none.MaxDelayFrames(1e9), 1);  // the size means nothing without a link
  // The ego's own message never goes over a link.
  EXPECT_EQ(link.Send(0, 0, 7, 0.0, TrackAt, boxes).delay_frames, 0);
}

TEST(ChannelLink, AMessageStillOnTheAirLeavesTheOlderOne) {
  // No delay, 10 Mbit/s, messages of 1 Mbit on even ticks (100 ms: one frame on the air) and
  // 0.1 Mbit on odd ones (10 ms): at an even tick its own message has not arrived, the odd one
  // before it has; at an odd tick its own has.
  const Channel channel(LinkConfig(0, 10));
  MessageSize size;
  size.max_bits = 1e6;
  size.bits_at = [](std::int64_t tick) { return tick % 2 == 0 ? 1e6 : 1e5; };
  ASSERT_EQ(channel.LinkPeriodFrames(size.max_bits), 1);
  for (std::int64_t t = 4; t < 12; ++t) {
    const Transmission m = channel.Send(1, 0, t, 10.0, TrackAt, size);
    ASSERT_TRUE(m.delivered);
    EXPECT_EQ(m.delay_frames, t % 2 == 0 ? 1 : 0) << t;
  }
}

TEST(ChannelLink, EachMessageIsLostOnceForEveryFrameItWouldBeTheNewest) {
  // Half the messages lost, drawn per message (its data's tick), not per receiving frame: a
  // message held for two frames (1.5 Mbit at 10 Mbit/s: sent every 2 frames) is there in both
  // or in neither. The same channel without loss (same seed: same send phase) says which
  // message is the newest.
  ChannelConfig c = LinkConfig(100, 10);
  const Channel lossless(c);
  c.loss = 0.5;
  const Channel channel(c);
  MessageSize size;
  size.max_bits = 1.5e6;
  int lost = 0;
  for (std::int64_t t = 10; t < 50; ++t) {
    const std::int64_t newest = lossless.Send(1, 0, t, 10.0, TrackAt, size).stamp;
    const Transmission m = channel.Send(1, 0, t, 10.0, TrackAt, size);
    EXPECT_EQ(m.delivered, !channel.Lost(1, 0, newest)) << t;
    if (m.delivered) {
      EXPECT_EQ(m.stamp, newest) << t;
    } else {
      EXPECT_EQ(m.reason, "lost") << t;
      ++lost;
    }
  }
  EXPECT_GT(lost, 5);  // about half of 40 frames (20 messages, each held 2 frames)
  EXPECT_LT(lost, 35);
}

TEST(ChannelLink, Validated) {
  ChannelConfig c = LinkConfig(0, -1);
  try {
    Channel bad(c);
    FAIL() << "a negative link was accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("channel.link_mbps"), std::string::npos) << e.what();
  }
  c.link_mbps = std::numeric_limits<double>::infinity();
  EXPECT_THROW(Channel{c}, Error);
}

}  // namespace
}  // namespace codiff::sim
