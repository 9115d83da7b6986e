// the wire format: envelopes and batches round-trip, and bad bytes are refused by name.
#include "net/wire.h"

#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <cstring>
#include <random>

#include "net/batch_channel.h"
#include "net/synthetic.h"
#include "tests/net/test_util.h"

namespace mcil::net {
namespace {

using testing::test_config;

template <class T>
bool same_span(std::span<const T> a, std::span<const T> b) {
  return a.size() == b.size() && (a.empty() || std::memcmp(a.data(), b.data(), a.size_bytes()) == 0);
}

void expect_same(const BatchView& a, const BatchView& b) {
  EXPECT_EQ(a.dataset, b.dataset);
  EXPECT_EQ(a.goal, b.goal);
  EXPECT_EQ(a.obs, b.obs);
  EXPECT_EQ(a.B, b.B);
  EXPECT_EQ(a.T, b.T);
  EXPECT_EQ(a.H, b.H);
  EXPECT_EQ(a.W, b.W);
  EXPECT_EQ(a.L, b.L);
  EXPECT_EQ(a.E, b.E);
  EXPECT_TRUE(same_span(a.lengths, b.lengths));
  EXPECT_TRUE(same_span(a.states, b.states));
  EXPECT_TRUE(same_span(a.pixels, b.pixels));
  EXPECT_TRUE(same_span(a.proprio, b.proprio));
  EXPECT_TRUE(same_span(a.actions, b.actions));
  EXPECT_TRUE(same_span(a.goal_state, b.goal_state));
  EXPECT_TRUE(same_span(a.goal_image, b.goal_image));
  EXPECT_TRUE(same_span(a.goal_proprio, b.goal_proprio));
  EXPECT_TRUE(same_span(a.tokens, b.tokens));
  EXPECT_TRUE(same_span(a.token_lengths, b.token_lengths));
  EXPECT_TRUE(same_span(a.embeddings, b.embeddings));
  EXPECT_TRUE(same_span(a.task_ids, b.task_ids));
  EXPECT_EQ(a.loader_seed, b.loader_seed);
  EXPECT_EQ(a.batch_index, b.batch_index);
  EXPECT_EQ(a.loader_nonce, b.loader_nonce);
}

std::string encode(const BatchView& v, uint64_t hash, const std::string& sender = "loader-7", uint64_t seq = 42) {
  proto::Batch b;
  batch_to_proto(v, &b);
  EnvelopeHeader h{hash, sender, seq};
  return encode_envelope(h, proto::BATCH, b);
}

std::span<const uint8_t> as_bytes(const std::string& s) {
  return {reinterpret_cast<const uint8_t*>(s.data()), s.size()};
}

TEST(Wire, BatchRoundTripEveryGoalAndObsKind) {
  const auto cfg = test_config("wire", {"sim.image_size=16"});
  const uint64_t hash = config_hash(cfg);
  const BatchLimits lim = batch_limits(cfg);
  for (auto obs : {proto::OBS_STATE, proto::OBS_PIXELS}) {
    for (auto goal : {proto::GOAL_STATE, proto::GOAL_IMAGE, proto::GOAL_LANG_TOKENS, proto::GOAL_LANG_EMBEDDING,
                      proto::GOAL_TASK_ID}) {
      SCOPED_TRACE(std::string(goal_kind_name(goal)) + (obs == proto::OBS_STATE ? " state" : " pixels"));
      SyntheticBatch sb(cfg, "play_goal", goal, obs, 5);
      sb.fill(3, 11);
      ASSERT_EQ(check_batch(sb.view(), lim), "");
      const std::string wire = encode(sb.view(), hash);
      proto::Batch scratch;
      BatchView got;
      std::string what;
      ASSERT_EQ(decode_batch(as_bytes(wire), hash, lim, &scratch, &got, &what), Drop::kNone) << what;
      expect_same(sb.view(), got);
      EXPECT_EQ(got.sender, "loader-7");
    }
  }
}

TEST(Wire, HandWrittenEnvelopeIsAProtobufEnvelope) {
  proto::Hello hello;
  hello.set_role("loader");
  hello.set_id(3);
  EnvelopeHeader h{0x1234567890abcdefull, "loader-3", 99};
  const std::string wire = encode_envelope(h, proto::HELLO, hello);
  proto::Envelope env;
  ASSERT_TRUE(env.ParseFromString(wire));
  EXPECT_EQ(env.version(), kWireVersion);
  EXPECT_EQ(env.config_hash(), 0x1234567890abcdefull);
  EXPECT_EQ(env.sender(), "loader-3");
  EXPECT_EQ(env.seq(), 99u);
  EXPECT_EQ(env.kind(), proto::HELLO);
  EXPECT_EQ(env.payload(), hello.SerializeAsString());
  // and what protobuf writes, we read.
  EnvelopeView v;
  std::string what;
  const std::string pb = env.SerializeAsString();
  ASSERT_EQ(read_envelope(as_bytes(pb), h.config_hash, proto::HELLO, &v, &what), Drop::kNone) << what;
  EXPECT_EQ(v.sender, "loader-3");
  EXPECT_EQ(v.seq, 99u);
}

TEST(Wire, RefusesWrongVersionHashKindAndGarbage) {
  const uint64_t hash = 77;
  proto::Envelope env;
  env.set_version(kWireVersion);
  env.set_config_hash(hash);
  env.set_sender("x");
  env.set_kind(proto::BATCH);
  env.set_payload("");
  EnvelopeView v;
  std::string what;
  auto check = [&](const proto::Envelope& e, proto::MessageKind want) {
    const std::string s = e.SerializeAsString();
    return read_envelope(as_bytes(s), hash, want, &v, &what);
  };
  EXPECT_EQ(check(env, proto::BATCH), Drop::kNone);
  auto e2 = env;
  e2.set_version(kWireVersion + 1);
  EXPECT_EQ(check(e2, proto::BATCH), Drop::kVersion);
  EXPECT_NE(what.find("wire version " + std::to_string(kWireVersion + 1)), std::string::npos) << what;
  // a loader of a build before restart nonces (version 1) would resend its batches after a
  // restart, and a build before the dashboard histories (version 2) would count them as unknown
  // kinds: both are refused by name.
  EXPECT_EQ(kWireVersion, 3u);
  e2.set_version(1);
  EXPECT_EQ(check(e2, proto::BATCH), Drop::kVersion);
  EXPECT_NE(what.find("wire version 1 from 'x'"), std::string::npos) << what;
  e2.set_version(2);
  EXPECT_EQ(check(e2, proto::BATCH), Drop::kVersion);
  EXPECT_NE(what.find("wire version 2 from 'x', this build speaks version 3"), std::string::npos) << what;
  e2 = env;
  e2.set_config_hash(hash + 1);
  EXPECT_EQ(check(e2, proto::BATCH), Drop::kConfigHash);
  EXPECT_NE(what.find("config hash"), std::string::npos) << what;
  EXPECT_EQ(check(env, proto::PARAMS), Drop::kKind);
  e2 = env;
  e2.clear_payload();
  EXPECT_EQ(check(e2, proto::BATCH), Drop::kMalformed);
  const std::string raw = env.SerializeAsString();
  std::string unknown_kind = raw;
  // kind is the varint after tag 0x28; make it 99.
  const size_t k = unknown_kind.find('\x28');
  ASSERT_NE(k, std::string::npos);
  unknown_kind[k + 1] = 99;
  EXPECT_EQ(read_envelope(as_bytes(unknown_kind), hash, proto::KIND_UNKNOWN, &v, &what), Drop::kKind);
  EXPECT_EQ(read_envelope({}, hash, proto::BATCH, &v, &what), Drop::kMalformed);
  const std::string garbage = "GET / HTTP/1.1\r\n\r\n";
  EXPECT_EQ(read_envelope(as_bytes(garbage), hash, proto::BATCH, &v, &what), Drop::kMalformed);
  // every proper prefix of a valid message is refused.
  for (size_t n = 0; n < raw.size(); ++n)
    EXPECT_NE(read_envelope(as_bytes(raw.substr(0, n)), hash, proto::BATCH, &v, &what), Drop::kNone) << n;
}

TEST(Wire, ShapeChecksNameTheField) {
  const auto cfg = test_config("shape");
  const BatchLimits lim = batch_limits(cfg);
  SyntheticBatch sb(cfg, "play_lang", proto::GOAL_LANG_TOKENS, proto::OBS_STATE, 4);
  BatchView v = sb.view();
  ASSERT_EQ(check_batch(v, lim), "");
  auto bad = v;
  bad.states = v.states.subspan(1);
  EXPECT_NE(check_batch(bad, lim).find("states has"), std::string::npos);
  bad = v;
  bad.T = lim.max_t + 1;
  EXPECT_NE(check_batch(bad, lim).find("T = "), std::string::npos);
  std::vector<int32_t> lengths(v.lengths.begin(), v.lengths.end());
  lengths[2] = 0;
  bad = v;
  bad.lengths = lengths;
  EXPECT_NE(check_batch(bad, lim).find("lengths has 0"), std::string::npos);
  std::vector<int32_t> tokens(v.tokens.begin(), v.tokens.end());
  tokens[5] = cfg.lang().vocab_size();
  bad = v;
  bad.tokens = tokens;
  EXPECT_NE(check_batch(bad, lim).find("token id"), std::string::npos);
  std::vector<float> states(v.states.begin(), v.states.end());
  states[7] = std::nanf("");
  bad = v;
  bad.states = states;
  EXPECT_NE(check_batch(bad, lim).find("NaN"), std::string::npos);
  std::vector<float> goal(static_cast<size_t>(v.B) * kStateDim, 0.f);
  bad = v;
  bad.goal_state = goal;  // a token-goal batch that also carries a state goal
  EXPECT_NE(check_batch(bad, lim).find("another goal field"), std::string::npos);
  bad = v;
  bad.goal = proto::GOAL_UNKNOWN;
  EXPECT_NE(check_batch(bad, lim).find("unknown goal kind"), std::string::npos);
}

// thousands of random mutations of a valid batch: decoding never crashes, and whatever it
// accepts is consistent with its own B, T and dims.
TEST(Wire, FuzzedBatchesNeverCrashAndAcceptedOnesAreConsistent) {
  const auto cfg = test_config("fuzz");
  const uint64_t hash = config_hash(cfg);
  const BatchLimits lim = batch_limits(cfg);
  SyntheticBatch sb(cfg, "play_lang", proto::GOAL_LANG_TOKENS, proto::OBS_STATE, 3);
  const std::string good = encode(sb.view(), hash);
  std::mt19937_64 rng(12345);
  proto::Batch scratch;
  int accepted = 0, rejected = 0;
  std::array<int, static_cast<int>(Drop::kCount)> by{};
  for (int i = 0; i < 5000; ++i) {
    std::string m = good;
    const int edits = 1 + static_cast<int>(rng() % 4);
    for (int e = 0; e < edits; ++e) {
      const size_t pos = rng() % m.size();
      switch (rng() % 5) {
        case 0:
          m[pos] ^= static_cast<char>(1u << (rng() % 8));
          break;  // bit flip
        case 1:
          m[pos] = static_cast<char>(rng());
          break;  // byte set
        case 2:
          m.resize(pos);
          break;  // truncate
        case 3:
          m.insert(pos, 1 + rng() % 8, static_cast<char>(rng()));
          break;
        default:
          m.erase(pos, 1 + rng() % 16);
          break;
      }
      if (m.empty()) m = "x";
    }
    BatchView v;
    std::string what;
    const Drop d = decode_batch(as_bytes(m), hash, lim, &scratch, &v, &what);
    ++by[static_cast<int>(d)];
    if (d == Drop::kNone) {
      ++accepted;
      ASSERT_EQ(check_batch(v, lim), "") << "accepted an inconsistent batch at mutation " << i;
      if (v.obs == proto::OBS_STATE) {
        ASSERT_EQ(static_cast<int64_t>(v.states.size()), int64_t{v.B} * v.T * kStateDim);
      }
    } else {
      ++rejected;
      EXPECT_FALSE(what.empty());
    }
  }
  EXPECT_GT(rejected, 2500);
  EXPECT_GT(accepted, 0);  // flips inside float payloads stay valid batches
  EXPECT_GT(by[static_cast<int>(Drop::kMalformed)], 0);
  EXPECT_GT(by[static_cast<int>(Drop::kShape)] + by[static_cast<int>(Drop::kPayload)], 0);
}

TEST(Wire, DropCounterCountsByReason) {
  DropCounter d("test");
  for (int i = 0; i < 100; ++i) d.add(Drop::kShape, "x");
  d.add(Drop::kVersion, "y");
  EXPECT_EQ(d.count(Drop::kShape), 100u);
  EXPECT_EQ(d.count(Drop::kVersion), 1u);
  EXPECT_EQ(d.count(Drop::kMalformed), 0u);
  EXPECT_EQ(d.total(), 101u);
}

TEST(Wire, RankEndpoints) {
  EXPECT_EQ(rank_endpoint("tcp://127.0.0.1:5570", 0), "tcp://127.0.0.1:5570");
  EXPECT_EQ(rank_endpoint("tcp://127.0.0.1:5570", 3), "tcp://127.0.0.1:5573");
  EXPECT_EQ(rank_endpoint("ipc:///tmp/b", 0), "ipc:///tmp/b");
  EXPECT_EQ(rank_endpoint("ipc:///tmp/b", 2), "ipc:///tmp/b.2");
  EXPECT_THROW(rank_endpoint("tcp://host:65535", 1), NetError);
  EXPECT_THROW(rank_endpoint("tcp://host:abc", 0), NetError);
}

// the restart nonce every message carries: one per process, another in a child process.
TEST(Wire, ProcessNonceIsStableInAProcessAndNewInAnother) {
  const uint64_t n = process_nonce();
  EXPECT_NE(n, 0u);
  EXPECT_EQ(process_nonce(), n);
  int fds[2];
  ASSERT_EQ(::pipe(fds), 0);
  const pid_t pid = ::fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    const uint64_t c = process_nonce();
    const ssize_t w = ::write(fds[1], &c, sizeof c);
    ::_exit(w == ssize_t(sizeof c) ? 0 : 1);
  }
  ::close(fds[1]);
  uint64_t child = 0;
  EXPECT_EQ(::read(fds[0], &child, sizeof child), ssize_t(sizeof child));
  ::close(fds[0]);
  int status = 0;
  ::waitpid(pid, &status, 0);
  EXPECT_NE(child, 0u);
  EXPECT_NE(child, n) << "a forked child must not speak with its parent's nonce";
}

TEST(Wire, GoalKindNamesMatchConfigNames) {
  for (const char* n : {"state", "image", "lang_scratch", "lang_pretrained", "task_id"})
    EXPECT_STREQ(goal_kind_name(goal_kind_from_name(n)), n);
  EXPECT_EQ(goal_kind_from_name("pixels"), proto::GOAL_UNKNOWN);
}

}  // namespace
}  // namespace mcil::net
