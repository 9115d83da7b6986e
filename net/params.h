// parameters from learner rank 0 to evaluators: latest wins (net/README.md "Params").
//
// The publisher binds an XPUB on net.params_endpoint; evaluators connect a SUB with ZMQ_CONFLATE
// (only the newest message is kept). A background thread sends each publication and re-sends
// the latest one whenever a new subscriber joins, so a late evaluator gets parameters at once
// instead of waiting train.publish_every steps, and 1 s and 4 s after it went out unless a newer
// one has, for a subscriber whose full pipe dropped it. The destructor waits for the first of
// these (at most 1 s), so the final parameters go out twice too.
#pragma once
#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <mutex>
#include <optional>
#include <span>
#include <string>
#include <thread>
#include <zmq.hpp>

#include "net/curve.h"
#include "net/wire.h"

namespace mcil::net {

class ParamsPublisher {
 public:
  // `endpoint` empty: net.params_endpoint.
  explicit ParamsPublisher(const proto::Config& cfg, std::string sender = "learner-0", std::string endpoint = "");
  ~ParamsPublisher();
  ParamsPublisher(const ParamsPublisher&) = delete;
  ParamsPublisher& operator=(const ParamsPublisher&) = delete;

  // copies `params` ([count] floats) into one message and hands it to the sending thread; returns
  // without waiting for the network. A publication not yet sent is replaced by a newer one.
  void publish(int64_t step, uint64_t layout_hash, std::span<const float> params);
  uint64_t sent() const { return sent_.load(); }                       // sends put on the wire, re-sends included
  uint64_t joins() const { return joins_.load(); }                     // subscriptions seen (late joiners)
  uint64_t auth_refused() const { return gate_.refused(); }            // CURVE handshakes with keys not admitted
  uint64_t auth_refused_keys() const { return gate_.refused_keys(); }  // distinct such keys
  const std::string& endpoint() const { return endpoint_; }

 private:
  void run();
  // at destruction, how long ZeroMQ may still spend sending what is queued
  static constexpr int kFinalLingerMs = 2000;

  std::string endpoint_;
  EnvelopeHeader header_;
  zmq::context_t ctx_{1};
  ServerGate gate_;
  zmq::socket_t xpub_;
  zmq::socket_t kick_tx_, kick_rx_;  // inproc pair: publish() wakes the sending thread at once
  std::thread thread_;
  std::mutex mu_;
  std::optional<zmq::message_t> pending_;
  std::atomic<bool> stop_{false};
  std::atomic<uint64_t> sent_{0}, joins_{0}, seq_{0};
};

struct ParamsView {
  int64_t step = 0;
  uint64_t layout_hash = 0;
  std::span<const float> data;  // [count]
  std::string sender;
  uint64_t seq = 0;
};

class ParamsSubscriber {
 public:
  // `layout_hash` 0 accepts any layout; otherwise others are dropped with a log line.
  // `endpoint` empty: net.params_endpoint.
  ParamsSubscriber(const proto::Config& cfg, uint64_t layout_hash = 0, std::string endpoint = "");
  ~ParamsSubscriber();

  // the newest publication not returned before, waiting up to timeout_ms (< 0: forever);
  // nullptr on timeout. Valid until the next call.
  const ParamsView* next(int timeout_ms);
  const DropCounter& drops() const { return drops_; }

 private:
  uint64_t hash_, layout_;
  zmq::context_t ctx_{1};
  zmq::socket_t sub_;
  proto::Params scratch_;
  ParamsView view_;
  DropCounter drops_;
  bool have_last_ = false;
  std::string last_sender_;
  uint64_t last_seq_ = 0;
};

}  // namespace mcil::net
