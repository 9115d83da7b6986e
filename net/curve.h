// CURVE authentication + encryption for every mcil socket when net.curve_key_dir is set
// (net/README.md "CURVE"). The key directory holds z85 key files (40 characters each):
//   server.pub, server.secret   learner ranks, params publisher, dashboard (the binding side)
//   client.pub, client.secret   loaders, evaluators, the learner's telemetry (the connecting side)
//   authorized/*.pub            further client public keys the servers admit (optional)
// Servers admit only client.pub and authorized/*.pub, through a ZAP handler; anyone else's
// handshake fails, so no stranger can inject batches, parameters or results.
#pragma once
#include <atomic>
#include <set>
#include <string>
#include <thread>
#include <zmq.hpp>

#include "proto/config.pb.h"

namespace mcil::net {

class CurveServer {
 public:
  // does nothing when net.curve_key_dir is empty. Otherwise loads the keys (throwing NetError
  // naming the file) and starts the ZAP handler of `ctx`; one per context, before any bind.
  CurveServer(zmq::context_t& ctx, const proto::NetConfig& n);
  ~CurveServer();
  CurveServer(const CurveServer&) = delete;
  CurveServer& operator=(const CurveServer&) = delete;

  void apply(zmq::socket_t& s) const;  // call before bind
  bool enabled() const { return enabled_; }
  uint64_t refused() const { return refused_.load(); }  // handshakes from unknown keys

 private:
  void run();
  bool enabled_ = false;
  std::string secret_;
  std::set<std::string> allowed_;  // z85 public keys
  std::set<std::string> logged_;   // refused keys already reported
  zmq::socket_t zap_;
  std::thread thread_;
  std::atomic<bool> stop_{false};
  std::atomic<uint64_t> refused_{0};
};

// sets the client keys and the server's public key on `s`; no-op when curve_key_dir is empty.
void curve_client(zmq::socket_t& s, const proto::NetConfig& n);

// writes fresh server and client key pairs into `dir` (secrets mode 0600); `mcil net-keygen`.
void curve_keygen(const std::string& dir);

}  // namespace mcil::net
