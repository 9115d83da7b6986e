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
// (ServerGate) with one ZAP domain per socket: a loader key cannot subscribe to parameters, an evaluator key
// cannot send batches or metrics, and a key of no role (a stranger) gets nowhere. A process needs
// only its own <role>.secret (its public key is derived from it) and the .pub of the roles it talks
// to, so a cluster can give each role's pods their own secret only (deploy/cluster/README.md).
#pragma once
#include <array>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <deque>
#include <initializer_list>
#include <map>
#include <mutex>
#include <set>
#include <string>
#include <thread>
#include <utility>
#include <vector>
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

// the ZAP handler of one context's binding sockets, on with or without CURVE: every handshake on
// them passes through it. It checks the client's key against the socket's allow-list (when
// net.curve_key_dir is set) and caps the socket's admitted connections at net.max_connections: a
// handshake past the cap is refused with ZAP status 300 (temporary), after which libzmq holds the
// connection until its handshake times out (kHandshakeMs) and the client then reconnects, so a
// refused client keeps trying every ~5 s and gets in once an admitted connection has closed.
// (A 400 would end the client's session for good: libzmq does not reconnect after it.)
//
// Admitted connections are counted without knowing which fd a ZAP request belongs to: a socket
// monitor reports each connection's fd when it is accepted and when it closes, and a connection
// still open kCountedAfterMs after it was accepted must have been admitted (every other one is
// closed by the handshake timeout); younger ones are counted by the admissions of the last
// kCountedAfterMs. That overcounts for a few seconds after a short-lived admitted connection
// closes, never undercounts, and never counts a refused or unfinished handshake, so strangers
// that never finish one take no place.
class ServerGate {
 public:
  static constexpr int kHandshakeMs = 5000;     // ZMQ_HANDSHAKE_IVL of the binding sockets
  static constexpr int kCountedAfterMs = 7000;  // kHandshakeMs and 2 s for a loaded IO thread
  // with net.curve_key_dir set, loads for each of `channels` the secret of its server role and the
  // allow-list of its client role (throwing NetError naming a missing or malformed file); then
  // starts the ZAP handler of `ctx`. One per context, before any bind.
  ServerGate(zmq::context_t& ctx, const proto::NetConfig& n, std::initializer_list<Channel> channels);
  ~ServerGate();
  ServerGate(const ServerGate&) = delete;
  ServerGate& operator=(const ServerGate&) = delete;

  // puts `s` behind the gate as channel `c` (call before bind): its ZAP domain, the handshake
  // timeout, a monitor of its connections, and CURVE server options when keys are set. Throws
  // NetError for a channel not given to the constructor. Owner thread only.
  void apply(zmq::socket_t& s, Channel c);
  uint64_t refused() const { return refused_.load(); }            // handshakes from keys not admitted
  uint64_t refused_keys() const { return refused_keys_.load(); }  // distinct such keys (at most 1000 counted)
  uint64_t over_cap() const { return over_cap_.load(); }          // handshakes refused past net.max_connections
  // the socket's admitted connections as the gate counts them (above), updated every 50 ms
  size_t connections(Channel c) const { return admitted_count_[static_cast<int>(c)].load(); }

 private:
  struct Served {
    bool on = false;                // a channel of this gate
    std::string secret;             // z85 secret key of the server role (CURVE only)
    std::set<std::string> allowed;  // z85 public keys of the client role (CURVE only)
  };
  struct Monitor {
    Channel channel;
    zmq::socket_t pair;  // the monitor's events: ZMQ_EVENT_ACCEPTED and _DISCONNECTED, with the fd
  };
  using Clock = std::chrono::steady_clock;
  void run();
  void drain_monitors();
  size_t admitted(int channel, Clock::time_point now);
  // the ZAP answer to one request: "200" or a refusal with its reason.
  std::pair<const char*, std::string> decide(const std::vector<zmq::message_t>& req);
  zmq::context_t& ctx_;
  bool curve_ = false;
  int max_connections_ = 0;
  std::array<Served, kChannelCount> served_;
  std::mutex mu_;                  // guards added_
  std::vector<Monitor> added_;     // monitors apply() made, not yet taken by the ZAP thread
  std::vector<Monitor> monitors_;  // ZAP thread only
  // ZAP thread only: each socket's open connections (fd -> when accepted) and its admissions of
  // the last kCountedAfterMs
  std::array<std::map<int, Clock::time_point>, kChannelCount> open_;
  std::array<std::deque<Clock::time_point>, kChannelCount> admissions_;
  std::array<std::atomic<size_t>, kChannelCount> admitted_count_{};
  std::set<std::string> logged_;      // refused keys already reported (ZAP thread only)
  Clock::time_point next_cap_log_{};  // the over-cap warning, at most one a minute
  uint64_t cap_unlogged_ = 0;
  zmq::socket_t zap_;
  std::thread thread_;
  std::atomic<bool> stop_{false};
  std::atomic<uint64_t> refused_{0}, refused_keys_{0}, over_cap_{0};
};

// makes `s` a CURVE client of channel `c`: the client role's key pair and the server role's public
// key; no-op when curve_key_dir is empty. Throws NetError naming a missing or malformed file.
void curve_client(zmq::socket_t& s, const proto::NetConfig& n, Channel c);

// writes a fresh key pair for every role (kKeyRoles) into `dir`, created if missing and made
// private: the directory mode 0700, every file 0600. Existing keys there are replaced.
// `mcil net-keygen`, `mcil run`.
void curve_keygen(const std::string& dir);

}  // namespace mcil::net
