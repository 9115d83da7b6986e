// messaging throughput for one cpu-config batch (B=32 sequences, T=32 steps):
//   state:    states [32,32,19] f32 + state goal          (~90 KB on the wire)
//   pixels64: pixels [32,32,64,64,3] u8 + proprio + image goal (~13 MB on the wire)
// BM_EncodeDecode: view -> proto -> envelope bytes -> decoded view, one thread, no sockets.
// BM_Transport: a BatchSender thread (encode + send) and the timed BatchReceiver (receive +
// decode + validate + credit), over tcp loopback with the default credits. Both ends share the
// machine's cores, as a loader and a learner on one host would.
#include <benchmark/benchmark.h>
#include <unistd.h>

#include <atomic>
#include <thread>

#include "net/batch_channel.h"
#include "net/params.h"
#include "net/synthetic.h"
#include "proto/config.h"

namespace mcil::net {
namespace {

proto::Config bench_config(bool pixels) {
  std::vector<std::string> sets = {"net.batch_endpoint=tcp://127.0.0.1:*"};
  if (pixels) sets.push_back("sim.image_size=64");
  return load_config("cpu", sets);
}

SyntheticBatch make(const proto::Config& cfg, bool pixels) {
  return SyntheticBatch(cfg, "play_goal", pixels ? proto::GOAL_IMAGE : proto::GOAL_STATE,
                        pixels ? proto::OBS_PIXELS : proto::OBS_STATE, cfg.train().batch_sequences());
}

void BM_EncodeDecode(benchmark::State& st) {
  const bool pixels = st.range(0);
  const auto cfg = bench_config(pixels);
  SyntheticBatch sb = make(cfg, pixels);
  const BatchLimits lim = batch_limits(cfg);
  const uint64_t hash = config_hash(cfg);
  proto::Batch out, in;
  EnvelopeHeader h{hash, "loader-1", 0};
  std::string wire;
  BatchView v;
  std::string what;
  for (auto _ : st) {
    batch_to_proto(sb.view(), &out);
    ++h.seq;
    const EnvelopeSizes s = envelope_sizes(h, proto::BATCH, out);
    wire.resize(s.total);
    write_envelope(h, proto::BATCH, out, s, reinterpret_cast<uint8_t*>(wire.data()));
    const Drop d =
        decode_batch({reinterpret_cast<const uint8_t*>(wire.data()), wire.size()}, hash, lim, &in, &v, &what);
    if (d != Drop::kNone) st.SkipWithError(what.c_str());
    benchmark::DoNotOptimize(v.states.data());
  }
  st.SetItemsProcessed(st.iterations());
  st.SetBytesProcessed(st.iterations() * static_cast<int64_t>(wire.size()));
  st.counters["wire_bytes"] = static_cast<double>(wire.size());
}

void BM_Transport(benchmark::State& st) {
  const bool pixels = st.range(0);
  const auto cfg = bench_config(pixels);
  BatchReceiver rx(cfg, 0, ReceiverOptions{"tcp://127.0.0.1:*", {"play_goal"}});
  std::atomic<bool> stop{false};
  std::thread loader([&] {
    SenderOptions opt;
    opt.endpoints = {rx.endpoint()};
    BatchSender tx(cfg, 1, opt);
    SyntheticBatch sb = make(cfg, pixels);
    while (!stop) tx.send(sb.view(), 50);
  });
  // warm up: connection and first credits.
  for (int i = 0; i < 4; ++i) rx.next("play_goal", 5000);
  const uint64_t bytes0 = rx.bytes();
  for (auto _ : st) {
    const BatchView* b = rx.next("play_goal", 5000);
    if (!b) {
      st.SkipWithError("no batch within 5 s");
      break;
    }
    benchmark::DoNotOptimize(b->actions.data());
  }
  st.SetItemsProcessed(st.iterations());
  st.SetBytesProcessed(static_cast<int64_t>(rx.bytes() - bytes0));
  stop = true;
  loader.join();
}

// publish -> subscriber has the floats, for a parameter buffer of range(0) floats (25M = 100 MB,
// about the paper-size model).
void BM_Params(benchmark::State& st) {
  const auto cfg = load_config("cpu", {"net.params_endpoint=ipc:///tmp/mcil-bench-params-" + std::to_string(getpid())});
  ParamsPublisher pub(cfg);
  ParamsSubscriber sub(cfg);
  std::vector<float> p(static_cast<size_t>(st.range(0)), 0.25f);
  int64_t step = 0;
  for (auto _ : st) {
    pub.publish(++step, 1, p);
    const ParamsView* v = sub.next(10000);
    if (!v || v->step != step || v->data.size() != p.size()) {
      st.SkipWithError("publication lost or wrong");
      break;
    }
  }
  st.SetItemsProcessed(st.iterations());
  st.SetBytesProcessed(st.iterations() * st.range(0) * 4);
}

BENCHMARK(BM_EncodeDecode)->ArgName("pixels")->Arg(0)->Arg(1)->Unit(benchmark::kMicrosecond)->UseRealTime();
BENCHMARK(BM_Transport)->ArgName("pixels")->Arg(0)->Arg(1)->Unit(benchmark::kMicrosecond)->UseRealTime();
BENCHMARK(BM_Params)->ArgName("floats")->Arg(1 << 20)->Arg(25'000'000)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
}  // namespace mcil::net

BENCHMARK_MAIN();
