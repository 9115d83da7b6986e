// CURVE authentication + encryption for every mcil socket when net.curve_key_dir is set
// (net/README.md "CURVE"), with one key pair per role and an allow-list per socket.
//
// The key directory holds z85 key files (40 characters each), written by `mcil net-keygen`:
//   learner.pub,   learner.secret     learner ranks: server of the batch and params sockets,
//                                     client of the dashboard's metrics socket
//   dashboard.pub, dashboard.secret   the dashboard: server of the metrics and results sockets
//   loader.pub,    loader.secret      loaders: clients of the batch socket
//   evaluator.pub, evaluator.secret   live evaluators: clients of the params and results sockets
//   <role>.<name>.pub                 further keys admitted as <role> (optional, e.g. loader.node7.pub)
// Each binding socket admits exactly one client role (channel_roles below), through a ZAP handler
// with one ZAP domain per socket: a loader key cannot subscribe to parameters, an evaluator key
// cannot send batches or metrics, and a key of no role (a stranger) gets nowhere. A process needs
// only its own <role>.secret (its public key is derived from it) and the .pub of the roles it talks
// to, so a cluster can give each role's pods their own secret only (deploy/cluster/README.md).
#pragma once
#include <array>
#include <atomic>
#include <cstdint>
#include <initializer_list>
#include <set>
#include <string>
#include <thread>
#include <zmq.hpp>

#include "net/wire.h"
#include "proto/config.pb.h"

namespace mcil::net {

// the four sockets that bind.
enum class Channel { kBatch = 0, kParams = 1, kMetrics = 2, kResults = 3 };
inline constexpr int kChannelCount = 4;

// a key file missing, damaged or not this process's to use: a setup error that stops the process
// (never a reason to go on without the socket).
struct KeyError : NetError {
  using NetError::NetError;
};

struct ChannelRoles {
  const char* name;    // "batch", "params", "metrics", "results"
  const char* domain;  // its ZAP domain: "mcil-<name>"
  const char* server;  // the key role it serves under: "learner" or "dashboard"
  const char* client;  // the only key role it admits: "loader", "evaluator" or "learner"
};
// batch: learner <- loader; params: learner <- evaluator; metrics: dashboard <- learner;
// results: dashboard <- evaluator.
const ChannelRoles& channel_roles(Channel c);

// every key role, in the order `mcil net-keygen` writes them.
inline constexpr const char* kKeyRoles[] = {"learner", "dashboard", "loader", "evaluator"};

class CurveServer {
 public:
  // does nothing when net.curve_key_dir is empty. Otherwise loads, for each of `channels`, the
  // secret of its server role and the allow-list of its client role (throwing NetError naming a
  // missing or malformed file) and starts the ZAP handler of `ctx`; one per context, before any bind.
  CurveServer(zmq::context_t& ctx, const proto::NetConfig& n, std::initializer_list<Channel> channels);
  ~CurveServer();
  CurveServer(const CurveServer&) = delete;
  CurveServer& operator=(const CurveServer&) = delete;

  // makes `s` a CURVE server of channel `c` (call before bind); throws NetError for a channel
  // not given to the constructor.
  void apply(zmq::socket_t& s, Channel c) const;
  bool enabled() const { return enabled_; }
  uint64_t refused() const { return refused_.load(); }            // handshakes from keys not admitted
  uint64_t refused_keys() const { return refused_keys_.load(); }  // distinct such keys (at most 1000 counted)

 private:
  struct Served {
    bool on = false;
    std::string secret;               // z85 secret key of the server role
    std::set<std::string> allowed;    // z85 public keys of the client role
  };
  void run();
  bool enabled_ = false;
  std::array<Served, kChannelCount> served_;
  std::set<std::string> logged_;  // refused keys already reported (ZAP thread only)
  zmq::socket_t zap_;
  std::thread thread_;
  std::atomic<bool> stop_{false};
  std::atomic<uint64_t> refused_{0}, refused_keys_{0};
};

// makes `s` a CURVE client of channel `c`: the client role's key pair and the server role's public
// key; no-op when curve_key_dir is empty. Throws NetError naming a missing or malformed file.
void curve_client(zmq::socket_t& s, const proto::NetConfig& n, Channel c);

// writes a fresh key pair for every role (kKeyRoles) into `dir`, created if missing and made
// private: the directory mode 0700, every file 0600. Existing keys there are replaced.
// `mcil net-keygen`, `mcil run`.
void curve_keygen(const std::string& dir);

}  // namespace mcil::net
