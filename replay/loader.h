// loader processes (`mcil loader`) and the learner's side of them: model::Batch <-> net::BatchView
// conversion, and LoaderFeed, which gives a learner rank one batch per context dataset per step
// from the loaders over net::BatchReceiver (replay/README.md "Loaders").
//
// a loader is a BatchBuilder with its own stream (loader_stream(id, nonce)), so loaders draw
// distinct batches, and a net::BatchSender to every learner rank. its n-th batch of dataset k is
// BatchBuilder(cfg, tok, seed, loader_stream(id, nonce)) after set_step(n), build(k): the batch
// carries (loader_seed = seed, loader_nonce = nonce, batch_index = n), so a receiver can rebuild
// it and compare. nonce is the process's net::process_nonce(), new at every start, so a loader
// restarted with the same id and seed sends new batches, not the ones it sent before.
#pragma once
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "model/batch.h"
#include "net/batch_channel.h"
#include "net/wire.h"
#include "replay/windows.h"

namespace mcil::replay {

// the BatchBuilder stream of loader `id` in the process with restart nonce `nonce` (the batch's
// loader_nonce): far from the learner ranks' streams (0..R-1), so a loader never draws what an
// in-process rank would, and another one after each restart (bit 63 set, 2^32 + id hashed with
// the nonce). nonce 0: 2^32 + id, the stream of loaders before restart nonces.
inline uint64_t loader_stream(uint32_t id, uint64_t nonce = 0) {
  const uint64_t base = (uint64_t(1) << 32) | id;
  return nonce == 0 ? base : derive_seed({base, nonce}) | (uint64_t(1) << 63);
}

// points a net::BatchView into a model::Batch for sending. actions are int32 bins in the model
// and uint8 on the wire, so they are narrowed into a buffer owned here (reused: no allocation
// once warm). the view is valid while `b` and this object are unchanged.
class BatchWire {
 public:
  // throws std::invalid_argument for what the wire cannot carry (bins >= 256).
  void to_view(const model::Batch& b, const std::string& dataset, net::BatchView* out);

 private:
  std::vector<uint8_t> actions_;
};

// copies a received view into `out` (reusing its buffers). returns "" or what the model cannot
// take (a goal kind or obs it does not know); shapes were already checked by the receiver.
std::string batch_from_view(const net::BatchView& v, model::Batch& out);

// a learner rank's batches from loaders: binds the rank's ROUTER (net.batch_endpoint port +
// rank) and takes one batch of each dataset per step.
class LoaderFeed {
 public:
  // `datasets` in the learner's order (BatchBuilder::name(k)); batches must have B sequences and
  // pass model::check_batch(shape). throws net::NetError if the endpoint cannot be bound.
  LoaderFeed(const proto::Config& cfg, int rank, std::vector<std::string> datasets, model::BatchShape shape, int B);
  ~LoaderFeed();

  // fills out[k] for every dataset k, waiting as long as it takes (logging every 10 s who is
  // missing). a batch the model would refuse is dropped with a log line and counted. returns
  // false, with out[] partly filled, once `stop()` is true while waiting.
  bool fill(model::Batch* out, const std::function<bool()>& stop);

  const std::string& endpoint() const { return rx_->endpoint(); }
  int alive_loaders() const { return rx_->alive_loaders(); }
  uint64_t refused() const { return refused_; }  // well-formed on the wire but not for this model
  net::BatchReceiver& receiver() { return *rx_; }

 private:
  std::unique_ptr<net::BatchReceiver> rx_;
  std::vector<std::string> datasets_;
  model::BatchShape shape_;
  int B_;
  uint64_t refused_ = 0;
};

}  // namespace mcil::replay
