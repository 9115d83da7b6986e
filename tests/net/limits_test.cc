// bounded memory on every receiving socket (net/README.md "Limits"): sizes per message kind
// checked before parsing, credit enforced on receipt, bounded peer tables, bounded repeated
// fields, names from the wire cut; and a flood of all of them at a learner rank leaves its
// memory bounded and its genuine loader delivering. Raw ZeroMQ sockets play the misbehaving
// peers; every wait is for a counter, with a deadline.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <set>
#include <string>
#include <thread>
#include <vector>
#include <zmq.hpp>

#include "net/batch_channel.h"
#include "net/health.h"
#include "net/history.h"
#include "net/synthetic.h"
#include "net/telemetry.h"
#include "net/wire.h"
#include "tests/net/test_util.h"

namespace mcil::net {
namespace {

using namespace std::chrono_literals;
using testing::test_config;
using Clock = std::chrono::steady_clock;

// an envelope of `kind` around `payload` (any bytes: a receiver that refuses it by size must not
// need to parse them).
std::string envelope(const proto::Config& cfg, proto::MessageKind kind, const std::string& sender,
                     const std::string& payload) {
  proto::Envelope e;
  e.set_version(kWireVersion);
  e.set_config_hash(config_hash(cfg));
  e.set_sender(sender);
  e.set_seq(1);
  e.set_kind(kind);
  e.set_payload(payload);
  return e.SerializeAsString();
}

// `n` bytes that parse as no message (0xff: a varint that never ends): a message of them counted
// as too_large, not bad_payload, was refused before it was parsed.
std::string junk(size_t n) { return std::string(n, '\xff'); }

std::string heartbeat(const proto::Config& cfg, const std::string& sender, uint64_t nonce) {
  proto::Heartbeat hb;
  hb.set_role("loader");
  hb.set_id(1);
  hb.set_nonce(nonce);
  return envelope(cfg, proto::HEARTBEAT, sender, hb.SerializeAsString());
}

std::string batch_message(const proto::Config& cfg, const std::string& sender, const BatchView& v) {
  proto::Batch pb;
  batch_to_proto(v, &pb);
  return envelope(cfg, proto::BATCH, sender, pb.SerializeAsString());
}

zmq::socket_t raw_socket(zmq::context_t& ctx, zmq::socket_type type, const std::string& endpoint) {
  zmq::socket_t s(ctx, type);
  s.set(zmq::sockopt::linger, 0);
  s.connect(endpoint);
  return s;
}

void put(zmq::socket_t& s, const std::string& m) { (void)s.send(zmq::buffer(m), zmq::send_flags::none); }

// polls `rx` (taking nothing) until `done()`, at most `limit`.
template <class F>
bool poll_until(BatchReceiver& rx, F done, std::chrono::milliseconds limit = 10000ms) {
  const auto until = Clock::now() + limit;
  while (!done()) {
    if (Clock::now() >= until) return false;
    rx.poll(10);
  }
  return true;
}

// heartbeats on `pub` until `dash` returns one from `who`: the subscription has arrived, so what
// `pub` sends from now on reaches `dash`, in order.
bool connected(zmq::socket_t& pub, TelemetryCollector& dash, const proto::Config& cfg, const std::string& who) {
  const auto until = Clock::now() + 10s;
  while (Clock::now() < until) {
    put(pub, heartbeat(cfg, who, 5));
    while (const Telemetry* t = dash.next(20))
      if (t->kind == proto::HEARTBEAT && t->sender == who) return true;
  }
  return false;
}

// a genuine loader (id `id`) sends batches of `dataset` (play_goal or play_lang) until `stop`.
void genuine_loader(const proto::Config& cfg, uint32_t id, const std::string& dataset, std::atomic<bool>* stop) {
  BatchSender tx(cfg, id);
  SyntheticBatch g(cfg, dataset, goal_kind_from_name(dataset == "play_lang" ? "lang_scratch" : "state"),
                   proto::OBS_STATE, 4);
  for (uint64_t i = 0; !*stop; ++i) {
    g.fill(id, i);
    (void)tx.send(g.view(), 50);
  }
}

// takes batches of `dataset` from `rx` until `n` from loader `id` came (at most 20 s); how many came.
int take_from(BatchReceiver& rx, const std::string& dataset, uint32_t id, int n) {
  int got = 0;
  const auto until = Clock::now() + 20s;
  while (got < n && Clock::now() < until)
    if (const BatchView* v = rx.next(dataset, 20); v && v->loader_id == id) ++got;
  return got;
}

size_t rss_bytes() {
  std::ifstream f("/proc/self/statm");
  size_t total = 0, resident = 0;
  f >> total >> resident;
  return resident * static_cast<size_t>(sysconf(_SC_PAGESIZE));
}

// the batch bound holds every legitimate batch (B = train.batch_sequences, every goal and
// observation kind, the most tokens) and is not much more than the largest; control kinds get
// kMaxControlBytes, params net.max_message_mb.
TEST(Limits, BatchBoundHoldsTheLargestLegitimateBatchOfEveryKind) {
  const auto cfg = test_config("bound", {"sim.image_size=16"});
  const size_t bound = max_batch_bytes(cfg);
  const int B = cfg.train().batch_sequences();
  size_t largest = 0;
  for (auto obs : {proto::OBS_STATE, proto::OBS_PIXELS})
    for (auto goal : {proto::GOAL_STATE, proto::GOAL_IMAGE, proto::GOAL_LANG_TOKENS, proto::GOAL_LANG_EMBEDDING,
                      proto::GOAL_TASK_ID}) {
      SyntheticBatch sb(cfg, "play_goal", goal, obs, B, batch_limits(cfg).max_tokens);
      const std::string m = batch_message(cfg, "loader-4294967295", sb.view());
      EXPECT_LE(m.size(), bound) << "obs " << obs << ", goal " << goal;
      largest = std::max(largest, m.size());
    }
  EXPECT_GT(2 * largest, bound) << "the bound should be near the largest legitimate batch";
  EXPECT_EQ(max_message_bytes(cfg, proto::BATCH), bound);
  for (auto kind : {proto::HELLO, proto::HEARTBEAT, proto::CREDIT, proto::METRICS, proto::EVAL_RESULT,
                    proto::METRICS_HISTORY, proto::RESULTS_HISTORY})
    EXPECT_EQ(max_message_bytes(cfg, kind), kMaxControlBytes) << kind;
  EXPECT_EQ(max_message_bytes(cfg, proto::PARAMS), static_cast<size_t>(cfg.net().max_message_mb()) << 20);
  EXPECT_GT(zmq_max_message(bound), static_cast<int64_t>(bound));
  EXPECT_EQ(cut_text(std::string(500, 'a'), 10), "aaaaaaa...");
  EXPECT_EQ(cut_text("short", 10), "short");
}

// a connection that sends past its credit: the excess is dropped and counted, never stashed; a
// connection holding no credit at all is refused before its batch is parsed.
TEST(Limits, UncreditedBatchesAreDroppedAndCountedNotStashed) {
  const auto cfg = test_config("credit");  // net.batch_credits 2; datasets play_goal, play_lang
  ASSERT_EQ(cfg.net().batch_credits(), 2);
  BatchReceiver rx(cfg, 0);
  zmq::context_t ctx(1);
  zmq::socket_t raw = raw_socket(ctx, zmq::socket_type::dealer, rx.endpoint());
  SyntheticBatch g(cfg, "play_goal", proto::GOAL_STATE, proto::OBS_STATE, 4);
  SyntheticBatch l(cfg, "play_lang", proto::GOAL_LANG_TOKENS, proto::OBS_STATE, 4);
  const std::string goal = batch_message(cfg, "loader-9", g.view()), lang = batch_message(cfg, "loader-9", l.view());
  put(raw, heartbeat(cfg, "loader-9", 99));    // first contact: 2 credits per dataset
  for (int i = 0; i < 5; ++i) put(raw, goal);  // 2 within the credit, 3 past it
  ASSERT_TRUE(poll_until(rx, [&] { return rx.drops().count(Drop::kCredit) >= 3; }))
      << "batches past the credit were not counted (stashed: " << rx.stashed() << ")";
  EXPECT_EQ(rx.stashed(), 2u);
  // taking one gives one credit back: one more is taken, the next is not
  ASSERT_NE(rx.next("play_goal", 1000), nullptr);
  put(raw, goal);
  put(raw, goal);
  ASSERT_TRUE(poll_until(rx, [&] { return rx.drops().count(Drop::kCredit) >= 4; }));
  EXPECT_EQ(rx.stashed(), 2u);
  // play_lang's two credits spent, the connection holds none: a batch is refused before it is
  // parsed (junk counted as no_credit, not bad_payload)
  put(raw, lang);
  put(raw, lang);
  put(raw, envelope(cfg, proto::BATCH, "loader-9", junk(1000)));
  ASSERT_TRUE(poll_until(rx, [&] { return rx.drops().count(Drop::kCredit) >= 5; }));
  EXPECT_EQ(rx.stashed(), 4u);
  EXPECT_EQ(rx.drops().count(Drop::kCredit), 5u);
  EXPECT_EQ(rx.drops().count(Drop::kPayload), 0u);
  EXPECT_EQ(rx.drops().total(), 5u);
}

// an oversized message of each kind, on each socket that takes it, is dropped and counted as
// too_large without being parsed (its payload is junk that would count as bad_payload); one just
// within its limit is parsed. Each socket then still serves its genuine peer.
TEST(Limits, OversizedMessagesOfEachKindAreDroppedUnparsedAndCounted) {
  const auto cfg = test_config("large", {"sim.image_size=16"});
  zmq::context_t ctx(1);
  const std::string big = junk(kMaxControlBytes + 1000);
  {  // the learner rank's socket: HELLO, HEARTBEAT, BATCH
    BatchReceiver rx(cfg, 0);
    ASSERT_EQ(rx.max_batch(), max_batch_bytes(cfg));
    zmq::socket_t raw = raw_socket(ctx, zmq::socket_type::dealer, rx.endpoint());
    put(raw, heartbeat(cfg, "loader-8", 88));
    put(raw, envelope(cfg, proto::HELLO, "loader-8", big));
    put(raw, envelope(cfg, proto::HEARTBEAT, "loader-8", big));
    put(raw, envelope(cfg, proto::BATCH, "loader-8", junk(rx.max_batch())));
    put(raw, envelope(cfg, proto::HELLO, "loader-8", junk(kMaxControlBytes - 100)));  // within: parsed
    ASSERT_TRUE(poll_until(rx, [&] { return rx.drops().total() >= 4; }));
    EXPECT_EQ(rx.drops().count(Drop::kTooLarge), 3u);
    EXPECT_EQ(rx.drops().count(Drop::kPayload), 1u) << "the hello within its limit is parsed (and is junk)";
    std::atomic<bool> stop{false};
    std::thread t(genuine_loader, cfg, 1u, "play_goal", &stop);
    EXPECT_EQ(take_from(rx, "play_goal", 1, 4), 4) << "a genuine loader should still deliver";
    stop = true;
    t.join();
  }
  {  // a loader's socket: CREDIT (and one with too many grants)
    const std::string ep = "ipc:///tmp/mcil-net-" + std::to_string(getpid()) + "-large-rank";
    zmq::socket_t rank(ctx, zmq::socket_type::router);
    rank.set(zmq::sockopt::linger, 0);
    rank.bind(ep);
    SenderOptions opt;
    opt.endpoints = {ep};
    BatchSender tx(cfg, 3, opt);
    zmq::message_t id, body;
    bool heard = false;
    const auto until = Clock::now() + 10s;
    while (!heard && Clock::now() < until) {
      tx.poll(10);  // it knocks (a hello every 50 ms) until a rank grants credit
      if (rank.recv(id, zmq::recv_flags::dontwait)) {
        (void)rank.recv(body);
        heard = true;
      }
    }
    ASSERT_TRUE(heard) << "the sender's hello did not arrive";
    auto to_sender = [&](const std::string& m) {
      (void)rank.send(zmq::buffer(id.data(), id.size()), zmq::send_flags::sndmore);
      (void)rank.send(zmq::buffer(m), zmq::send_flags::none);
    };
    proto::Credit many, ok;
    for (int i = 0; i <= kMaxRepeated; ++i) {
      auto* g = many.add_grants();
      g->set_dataset("play_goal");
      g->set_n(1);
    }
    auto* g = ok.add_grants();
    g->set_dataset("play_goal");
    g->set_n(2);
    to_sender(envelope(cfg, proto::CREDIT, "learner-0", big));
    to_sender(envelope(cfg, proto::CREDIT, "learner-0", many.SerializeAsString()));
    to_sender(envelope(cfg, proto::CREDIT, "learner-0", ok.SerializeAsString()));
    const auto until2 = Clock::now() + 10s;
    while (tx.credits("play_goal") < 2 && Clock::now() < until2) tx.poll(10);
    EXPECT_EQ(tx.credits("play_goal"), 2) << "only the well-formed credit counts";
    EXPECT_EQ(tx.drops().count(Drop::kTooLarge), 1u);
    EXPECT_EQ(tx.drops().count(Drop::kShape), 1u) << "a credit of more than kMaxRepeated grants";
    EXPECT_EQ(tx.drops().count(Drop::kPayload), 0u);
  }
  {  // the dashboard's sockets: METRICS or EVAL_RESULT, HELLO, HEARTBEAT on each
    TelemetryCollector dash(cfg);
    for (auto stream : {Stream::kMetrics, Stream::kResults}) {
      const bool metrics = stream == Stream::kMetrics;
      const std::string who = metrics ? "learner-0" : "evaluator-1";
      zmq::socket_t pub =
          raw_socket(ctx, zmq::socket_type::pub, metrics ? cfg.net().metrics_endpoint() : cfg.net().results_endpoint());
      ASSERT_TRUE(connected(pub, dash, cfg, who)) << who;
      const uint64_t before = dash.drops().count(Drop::kTooLarge);
      const proto::MessageKind own = metrics ? proto::METRICS : proto::EVAL_RESULT;
      for (auto kind : {own, proto::HELLO, proto::HEARTBEAT}) put(pub, envelope(cfg, kind, who, big));
      // then a well-formed one: once it is returned, the three before it have been seen
      proto::Metrics m;
      m.set_step(7);
      proto::EvalResult r;
      r.set_suite("multi18");
      r.set_task("open_drawer");
      put(pub, envelope(cfg, own, who, metrics ? m.SerializeAsString() : r.SerializeAsString()));
      bool got = false;
      const auto until = Clock::now() + 10s;
      while (!got && Clock::now() < until)
        if (const Telemetry* t = dash.next(20)) got = t->kind == own;
      EXPECT_TRUE(got) << who;
      EXPECT_EQ(dash.drops().count(Drop::kTooLarge) - before, 3u) << who;
    }
    EXPECT_EQ(dash.drops().count(Drop::kPayload), 0u);
  }
}

// repeated fields past kMaxRepeated are refused (a small HELLO of many empty entries expands
// about 20-fold when parsed); names from the wire are cut, with "...".
TEST(Limits, RepeatedFieldsPastTheirBoundAreRefusedAndNamesCut) {
  const auto cfg = test_config("repeated");
  zmq::context_t ctx(1);
  proto::Hello h;
  h.set_role("loader");
  for (int i = 0; i < 20000; ++i) h.add_datasets("");
  const std::string hello = h.SerializeAsString();
  ASSERT_LT(hello.size() + 100, kMaxControlBytes);  // within the size limit: only the count refuses it
  {
    BatchReceiver rx(cfg, 0);
    zmq::socket_t raw = raw_socket(ctx, zmq::socket_type::dealer, rx.endpoint());
    put(raw, envelope(cfg, proto::HELLO, "loader-7", hello));
    put(raw, envelope(cfg, proto::HELLO, std::string(1000, 'x'), proto::Hello().SerializeAsString()));
    ASSERT_TRUE(poll_until(rx, [&] { return rx.peers().size() >= 2; }));
    EXPECT_EQ(rx.drops().count(Drop::kShape), 1u);
    EXPECT_EQ(rx.drops().total(), 1u);
    for (const auto& p : rx.peers()) EXPECT_LE(p.sender().size(), kMaxNameBytes) << p.sender();
  }
  {
    TelemetryCollector dash(cfg);
    zmq::socket_t pub = raw_socket(ctx, zmq::socket_type::pub, cfg.net().metrics_endpoint());
    ASSERT_TRUE(connected(pub, dash, cfg, "learner-0"));
    proto::Metrics values, peers, fine;
    for (int i = 0; i <= kMaxRepeated; ++i) {
      auto* v = values.add_values();
      v->set_name("m" + std::to_string(i));
      v->set_value(i);
      peers.add_peers()->set_sender("loader-" + std::to_string(i));
    }
    fine.set_step(3);
    auto* v = fine.add_values();
    v->set_name(std::string(1000, 'n'));
    v->set_value(1);
    put(pub, envelope(cfg, proto::METRICS, "learner-0", values.SerializeAsString()));
    put(pub, envelope(cfg, proto::METRICS, "learner-0", peers.SerializeAsString()));
    put(pub, envelope(cfg, proto::HELLO, "learner-0", hello));
    put(pub, envelope(cfg, proto::METRICS, "learner-0", fine.SerializeAsString()));
    int64_t step = -1;
    std::string name;
    const auto until = Clock::now() + 10s;
    while (step < 0 && Clock::now() < until)
      if (const Telemetry* t = dash.next(20); t && t->kind == proto::METRICS) {
        step = t->metrics.step();
        name = t->metrics.values_size() ? t->metrics.values(0).name() : "";
      }
    EXPECT_EQ(step, 3) << "the well-formed metrics came first or not at all";
    EXPECT_EQ(name.size(), kMaxNameBytes) << "metric names from the wire are cut";
    EXPECT_TRUE(name.size() >= 3 && name.compare(name.size() - 3, 3, "...") == 0) << name;
    EXPECT_EQ(dash.drops().count(Drop::kShape), 3u);
  }
}

// crafted histories at the dashboard's sockets (net/history.h): more points than
// kMaxHistoryPoints, bytes that do not match the count, steps going back, more tallies than
// kMaxRepeated, more successes than episodes, NaN stage shares are refused as bad_shape, a
// history of the other stream as wrong_kind and an oversized one as too_large before it is
// parsed; NaN values in a well-formed history are taken (the view shows them as gaps); names
// are cut; and the genuine history after them all is taken.
TEST(Limits, CraftedHistoriesAreRefusedAndTheDashboardGoesOn) {
  const auto cfg = test_config("histories");
  zmq::context_t ctx(1);
  TelemetryCollector dash(cfg);
  zmq::socket_t metrics = raw_socket(ctx, zmq::socket_type::pub, cfg.net().metrics_endpoint());
  zmq::socket_t results = raw_socket(ctx, zmq::socket_type::pub, cfg.net().results_endpoint());
  ASSERT_TRUE(connected(metrics, dash, cfg, "learner-0"));
  ASSERT_TRUE(connected(results, dash, cfg, "evaluator-1"));
  History h(64);
  for (int64_t i = 0; i < 50; ++i) h.add({10 * (i + 1), 0, i == 3 ? std::nan("") : 1.0 / (i + 1)});
  proto::MetricHistory good = metric_history_message("loss", h);
  good.set_name(std::string(300, 'n'));  // longer than a publisher sends: the receiver cuts it
  proto::MetricHistory many = good, short_bytes = good, back = good;
  many.set_count(kMaxHistoryPoints + 8);
  const std::string zeros(size_t{8} * many.count(), '\0');
  many.set_steps(zeros);  // (also not increasing: the count alone must refuse it first)
  many.set_unix_ms(zeros);
  many.set_values(zeros);
  ASSERT_LT(many.ByteSizeLong() + 200, kMaxControlBytes) << "within the size limit: only the count refuses it";
  short_bytes.mutable_values()->resize(good.values().size() - 1);
  const int64_t earlier = 5;
  std::memcpy(back.mutable_steps()->data() + 8 * 20, &earlier, 8);
  proto::ResultHistory tallies, lying, nan_stages, fine;
  tallies.set_param_step(100);
  for (int i = 0; i <= kMaxRepeated; ++i) {
    auto* t = tallies.add_tallies();
    t->set_suite("multi18");
    t->set_task("knock");
  }
  lying.set_param_step(100);
  auto* t = lying.add_tallies();
  t->set_suite("multi18");
  t->set_task("knock");
  t->set_ok(9);
  t->set_n(3);
  nan_stages = lying;
  nan_stages.mutable_tallies(0)->set_ok(1);
  nan_stages.mutable_tallies(0)->set_stages(std::nan(""));
  fine = lying;
  fine.mutable_tallies(0)->set_ok(2);
  fine.mutable_tallies(0)->set_stages(2);
  fine.mutable_tallies(0)->set_task(std::string(300, 't'));
  put(metrics, envelope(cfg, proto::METRICS_HISTORY, "learner-0", many.SerializeAsString()));
  put(metrics, envelope(cfg, proto::METRICS_HISTORY, "learner-0", short_bytes.SerializeAsString()));
  put(metrics, envelope(cfg, proto::METRICS_HISTORY, "learner-0", back.SerializeAsString()));
  put(metrics, envelope(cfg, proto::METRICS_HISTORY, "learner-0", junk(kMaxControlBytes + 10)));
  put(metrics, envelope(cfg, proto::RESULTS_HISTORY, "learner-0", fine.SerializeAsString()));
  put(results, envelope(cfg, proto::RESULTS_HISTORY, "evaluator-1", tallies.SerializeAsString()));
  put(results, envelope(cfg, proto::RESULTS_HISTORY, "evaluator-1", lying.SerializeAsString()));
  put(results, envelope(cfg, proto::RESULTS_HISTORY, "evaluator-1", nan_stages.SerializeAsString()));
  put(results, envelope(cfg, proto::METRICS_HISTORY, "evaluator-1", good.SerializeAsString()));
  put(metrics, envelope(cfg, proto::METRICS_HISTORY, "learner-0", good.SerializeAsString()));
  put(results, envelope(cfg, proto::RESULTS_HISTORY, "evaluator-1", fine.SerializeAsString()));
  std::vector<proto::MetricHistory> got_metrics;
  std::vector<proto::ResultHistory> got_results;
  const auto until = Clock::now() + 10s;
  while ((got_metrics.empty() || got_results.empty()) && Clock::now() < until)
    if (const Telemetry* m = dash.next(20)) {
      if (m->kind == proto::METRICS_HISTORY) got_metrics.push_back(m->metric_history);
      if (m->kind == proto::RESULTS_HISTORY) got_results.push_back(m->result_history);
    }
  ASSERT_EQ(got_metrics.size(), 1u) << "only the well-formed history is taken";
  ASSERT_EQ(got_results.size(), 1u);
  const auto pts = history_points(got_metrics[0]);
  ASSERT_EQ(pts.size(), 50u);
  EXPECT_EQ(pts.front().step, 10);
  EXPECT_TRUE(std::isnan(pts[3].value)) << "a NaN value is a gap, not a reason to refuse";
  EXPECT_EQ(got_metrics[0].name().size(), kMaxNameBytes);
  EXPECT_EQ(got_results[0].tallies(0).task().size(), kMaxNameBytes) << "names from the wire are cut";
  EXPECT_EQ(got_results[0].tallies(0).ok(), 2);
  EXPECT_EQ(dash.drops().count(Drop::kShape), 6u);
  EXPECT_EQ(dash.drops().count(Drop::kKind), 2u);
  EXPECT_EQ(dash.drops().count(Drop::kTooLarge), 1u);
  EXPECT_EQ(dash.drops().count(Drop::kPayload), 0u);
}

// 10,000 distinct sender names leave the peer table at its cap (new ones refused while all are
// alive, a dead one's place taken after); at a learner rank, its genuine loader keeps delivering.
TEST(Limits, TenThousandSenderNamesLeaveThePeerTableAtItsCap) {
  {
    PeerTable t(500);
    const auto t0 = PeerTable::Clock::now();
    int fresh = 0;
    for (int i = 0; i < 10000; ++i) fresh += t.heard("x-" + std::to_string(i), t0);
    EXPECT_EQ(t.size(), PeerTable::kMaxPeers);
    EXPECT_EQ(fresh, static_cast<int>(PeerTable::kMaxPeers));
    EXPECT_EQ(t.refused(), 10000u - PeerTable::kMaxPeers);
    EXPECT_FALSE(t.admit("y", t0 + 100ms)) << "every peer is alive";
    EXPECT_TRUE(t.heard("y", t0 + 600ms)) << "a dead peer makes room";
    EXPECT_EQ(t.size(), PeerTable::kMaxPeers);
  }
  auto cfg = test_config("names");
  cfg.mutable_net()->set_peer_timeout_ms(60000);  // every name stays alive while the test runs
  BatchReceiver rx(cfg, 0);
  std::atomic<bool> stop{false}, sent_all{false}, done_reading{false};
  std::thread loader(genuine_loader, cfg, 1u, "play_goal", &stop);
  EXPECT_EQ(take_from(rx, "play_goal", 1, 3), 3);
  const std::string ep = rx.endpoint();
  std::thread flood([&] {
    zmq::context_t ctx(1);
    zmq::socket_t raw = raw_socket(ctx, zmq::socket_type::dealer, ep);
    for (int i = 0; i < 10000; ++i) put(raw, heartbeat(cfg, "name-" + std::to_string(i), 1000 + i));
    sent_all = true;
    const auto until = Clock::now() + 60s;  // open until everything was read (closing drops what is queued)
    while (!done_reading && Clock::now() < until) std::this_thread::sleep_for(5ms);
  });
  const uint64_t over = 10000 - (PeerTable::kMaxPeers - 1);  // loader-1 holds one place
  const auto until = Clock::now() + 30s;
  while (!(sent_all && rx.drops().count(Drop::kPeers) >= over) && Clock::now() < until)
    (void)rx.next("play_goal", 20);  // reads everything, takes the loader's batches
  done_reading = true;
  flood.join();
  EXPECT_EQ(rx.drops().count(Drop::kPeers), over);
  EXPECT_EQ(rx.peers().size(), PeerTable::kMaxPeers);
  EXPECT_LE(rx.connections(), 2u);
  EXPECT_EQ(take_from(rx, "play_goal", 1, 5), 5) << "the genuine loader should keep delivering";
  stop = true;
  loader.join();
}

// the batch socket at net.max_connections 2: of four clients two are heard, the other two are
// refused at their handshakes (over_cap counts them; libzmq retries them every ~5 s), one of them
// gets in once an admitted client has closed (counted free up to kCountedAfterMs later) and the
// fourth does not; with every client closed the socket counts no connection.
TEST(Limits, ConnectionsPastTheCapAreRefusedUntilOneCloses) {
  auto cfg = test_config("cap", {"net.max_connections=2"});
  cfg.mutable_net()->set_peer_timeout_ms(60000);  // nobody becomes replaceable while the test runs
  BatchReceiver rx(cfg, 0);
  zmq::context_t ctx(1);
  std::vector<zmq::socket_t> clients;
  for (int i = 0; i < 4; ++i) clients.push_back(raw_socket(ctx, zmq::socket_type::dealer, rx.endpoint()));
  auto beat = [&] {  // a heartbeat from every open client (queued while refused), then the rank reads
    for (size_t i = 0; i < clients.size(); ++i)
      if (clients[i])
        (void)clients[i].send(zmq::buffer(heartbeat(cfg, "client-" + std::to_string(i), 100 + i)),
                              zmq::send_flags::dontwait);
    rx.poll(20);
  };
  auto heard = [&] {
    std::set<std::string> s;
    for (const auto& p : rx.peers()) s.insert(p.sender());
    return s;
  };
  const auto retries = std::chrono::milliseconds(4 * ServerGate::kCountedAfterMs);  // a few retries' time
  auto until = Clock::now() + retries;
  while ((heard().size() < 2 || rx.gate().over_cap() < 2) && Clock::now() < until) beat();
  for (int i = 0; i < 100; ++i) beat();  // two seconds more: nobody else gets in
  const std::set<std::string> first = heard();
  ASSERT_EQ(first.size(), 2u);
  EXPECT_GE(rx.gate().over_cap(), 2u) << "both other clients should have been refused";
  EXPECT_EQ(rx.gate().refused(), 0u) << "no key was refused: CURVE is off";
  EXPECT_EQ(rx.gate().connections(Channel::kBatch), 2u);

  clients[std::stoi(first.begin()->substr(7))].close();
  const uint64_t refused_before = rx.gate().over_cap();
  until = Clock::now() + retries;
  while (heard().size() < 3 && Clock::now() < until) beat();
  const std::set<std::string> second = heard();
  EXPECT_EQ(second.size(), 3u) << "no waiting client took the closed one's place";
  for (const std::string& name : first) EXPECT_EQ(second.count(name), 1u) << name;
  until = Clock::now() + std::chrono::milliseconds(ServerGate::kCountedAfterMs);
  while (Clock::now() < until) beat();  // the fourth client retries at least once more
  EXPECT_EQ(heard().size(), 3u) << "the fourth client got in past the cap";
  EXPECT_GT(rx.gate().over_cap(), refused_before) << "the fourth client stopped retrying";

  for (auto& c : clients) c.close();
  until = Clock::now() + retries;
  while (rx.gate().connections(Channel::kBatch) > 0 && Clock::now() < until) rx.poll(20);
  EXPECT_EQ(rx.gate().connections(Channel::kBatch), 0u) << "closed connections still counted";
}

// a flood at one learner rank: 2,000 valid batches past the connection's credit, 200 oversized
// hellos, 10 oversized batches and 2,000 made-up sender names. The rank's memory grows by less
// than 64 MiB (stashed, the uncredited batches alone would be ~180 MB) and its genuine loader
// keeps delivering throughout.
TEST(Limits, FloodKeepsMemoryBoundedAndTheLoaderDelivering) {
  auto cfg = test_config("flood", {"sim.image_size=16"});
  // a stall of the loaded machine does not make the genuine senders dead (and so replaceable by
  // made-up names) within the test
  cfg.mutable_net()->set_peer_timeout_ms(5000);
  BatchReceiver rx(cfg, 0);
  // the genuine loader sends play_lang, the learner takes play_lang: the flood's play_goal
  // batches would pile up in the stash if they were taken past their credit.
  std::atomic<bool> stop{false}, sent_all{false}, done_reading{false};
  std::thread loader(genuine_loader, cfg, 1u, "play_lang", &stop);
  EXPECT_EQ(take_from(rx, "play_lang", 1, 10), 10);
  const size_t before = rss_bytes();
  const std::string ep = rx.endpoint();
  const size_t max_batch = rx.max_batch();
  constexpr int kBatches = 2000, kNames = 2000, kBigHellos = 200, kBigBatches = 10;
  std::thread flood([&] {
    zmq::context_t ctx(1);
    zmq::socket_t raw(ctx, zmq::socket_type::dealer);
    raw.set(zmq::sockopt::linger, 0);
    raw.set(zmq::sockopt::sndhwm, 16);  // this process's own queue must not hide the receiver's
    raw.connect(ep);
    SyntheticBatch g(cfg, "play_goal", proto::GOAL_STATE, proto::OBS_STATE, cfg.train().batch_sequences());
    const std::string b = batch_message(cfg, "loader-66", g.view());
    const std::string big_hello = envelope(cfg, proto::HELLO, "loader-66", junk(kMaxControlBytes + 1000));
    const std::string big_batch = envelope(cfg, proto::BATCH, "loader-66", junk(max_batch));
    put(raw, heartbeat(cfg, "loader-66", 66));
    for (int i = 0; i < kBatches; ++i) {
      put(raw, b);
      put(raw, heartbeat(cfg, "churn-" + std::to_string(i), 5000 + i));
      if (i % (kBatches / kBigHellos) == 0) put(raw, big_hello);
      if (i % (kBatches / kBigBatches) == 0) put(raw, big_batch);
    }
    sent_all = true;
    const auto until = Clock::now() + 60s;  // open until everything was read
    while (!done_reading && Clock::now() < until) std::this_thread::sleep_for(5ms);
  });
  static_assert(kNames == kBatches, "one made-up name per batch");
  const uint64_t uncredited = kBatches - 2;  // the first contact granted 2 play_goal credits
  size_t peak = before;
  int taken = 0;
  const auto until = Clock::now() + 60s;
  while (!(sent_all && rx.drops().count(Drop::kCredit) >= uncredited &&
           rx.drops().count(Drop::kTooLarge) >= static_cast<uint64_t>(kBigHellos + kBigBatches)) &&
         Clock::now() < until) {
    if (const BatchView* v = rx.next("play_lang", 20); v && v->loader_id == 1) ++taken;
    peak = std::max(peak, rss_bytes());
  }
  done_reading = true;
  flood.join();
  EXPECT_EQ(rx.drops().count(Drop::kCredit), uncredited);
  EXPECT_EQ(rx.drops().count(Drop::kTooLarge), static_cast<uint64_t>(kBigHellos + kBigBatches));
  EXPECT_LE(rx.stashed(), 4u) << "the flood's 2 credited batches, the loader's play_goal none, its play_lang 2";
  EXPECT_LE(rx.peers().size(), PeerTable::kMaxPeers);
  EXPECT_LT(peak - before, size_t{64} << 20)
      << "RSS grew from " << (before >> 20) << " MiB to " << (peak >> 20) << " MiB";
  EXPECT_GT(taken, 0) << "the genuine loader delivered nothing during the flood";
  EXPECT_EQ(take_from(rx, "play_lang", 1, 10), 10) << "the genuine loader should keep delivering after it";
  stop = true;
  loader.join();
}

}  // namespace
}  // namespace mcil::net
