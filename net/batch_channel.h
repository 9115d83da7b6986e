// batches from loaders to learner ranks, with credit-based flow control (net/README.md).
//
// Each learner rank binds a ROUTER on its own endpoint (net.batch_endpoint, port + rank); every
// loader connects one DEALER to every rank. A rank grants each loader net.batch_credits credits
// per context dataset when it first hears from it, and one more each time the learner takes a
// batch of that loader and dataset. A loader sends a batch only against a credit, so a slow
// learner blocks its loaders (bounded memory everywhere) and every batch goes to exactly one rank.
//
//   loader:  BatchSender sender(cfg, loader_id);  sender.send(view);   // blocks without credit
//   learner: BatchReceiver rx(cfg, rank);  const BatchView* b = rx.next("play_goal", 1000);
#pragma once
#include <chrono>
#include <cstdint>
#include <deque>
#include <map>
#include <memory>
#include <string>
#include <string_view>
#include <vector>
#include <zmq.hpp>

#include "common/log.h"
#include "net/curve.h"
#include "net/health.h"
#include "net/wire.h"

namespace mcil::net {

// "tcp://host:5570" rank 2 -> "tcp://host:5572"; "ipc:///tmp/b" rank 2 -> "ipc:///tmp/b.2".
// throws NetError if the port would leave 1..65535.
std::string rank_endpoint(const std::string& base, int rank);

// the context datasets of a config (train.datasets[].name), in order.
std::vector<std::string> dataset_names(const proto::Config& cfg);

struct SenderOptions {
  std::vector<std::string> endpoints;  // empty: rank_endpoint(net.batch_endpoint, r), r < net.learner_ranks
  std::vector<std::string> datasets;   // advertised in Hello (informational)
  std::string role = "loader";
  uint64_t nonce = 0;  // restart nonce sent with every message (Hello.nonce); 0: net::process_nonce()
};

class BatchSender {
 public:
  BatchSender(const proto::Config& cfg, uint32_t loader_id, SenderOptions opt = {});
  ~BatchSender();
  BatchSender(const BatchSender&) = delete;
  BatchSender& operator=(const BatchSender&) = delete;

  // checks `b` (throws NetError naming what is wrong: a loader bug), waits until some rank has
  // granted credit for b.dataset (timeout_ms < 0: as long as it takes), and sends it to that
  // rank. Returns the rank, or -1 on timeout. b.loader_id and b.loader_nonce are replaced by this
  // sender's id and nonce. Heartbeats keep going while it waits.
  int send(const BatchView& b, int timeout_ms = -1);
  // takes credits and sends due heartbeats without sending a batch (call when idle).
  void poll(int timeout_ms = 0);

  int credits(std::string_view dataset) const;  // summed over ranks
  uint64_t sent() const { return sent_; }
  double blocked_seconds() const { return blocked_s_; }  // time spent in send() waiting for credit
  const DropCounter& drops() const { return drops_; }
  const std::string& name() const { return header_.sender; }
  uint64_t nonce() const { return nonce_; }

 private:
  struct Rank {
    std::string endpoint;
    zmq::socket_t sock;
    std::map<std::string, int, std::less<>> credits;
    bool ever_credited = false;
    std::chrono::steady_clock::time_point next_beat{};
  };
  void handle(Rank& r, int rank_index);
  void beat(std::chrono::steady_clock::time_point now, bool force);
  bool send_msg(Rank& r, zmq::message_t& msg);

  proto::Config cfg_;
  uint32_t id_;
  SenderOptions opt_;
  uint64_t nonce_;
  BatchLimits limits_;
  zmq::context_t ctx_{1};
  std::vector<Rank> ranks_;
  std::vector<zmq::pollitem_t> items_;
  EnvelopeHeader header_;
  proto::Batch scratch_;
  proto::Credit credit_;
  DropCounter drops_;
  std::string status_;
  uint64_t sent_ = 0;
  double blocked_s_ = 0;
  size_t next_rank_ = 0;
  std::chrono::steady_clock::time_point last_wait_warn_{};
};

struct ReceiverOptions {
  std::string endpoint;               // empty: rank_endpoint(net.batch_endpoint, rank)
  std::vector<std::string> datasets;  // empty: dataset_names(cfg); batches of others are dropped
};

// Bounded memory (net/README.md "Limits"): a frame larger than max_batch_bytes(cfg) is refused
// before it is read (ZeroMQ cuts one larger than zmq_max_message of that), hellos and heartbeats
// larger than kMaxControlBytes before they are parsed; a batch of a dataset its connection holds
// no credit for is dropped (Drop::kCredit), not stashed, so at most kMaxConnections x datasets x
// net.batch_credits batches are stashed; at most PeerTable::kMaxPeers sender names and
// kMaxConnections connections are tracked (Drop::kPeers past either).
class BatchReceiver {
 public:
  static constexpr size_t kMaxConnections = 4 * PeerTable::kMaxPeers;  // connections holding credit
  BatchReceiver(const proto::Config& cfg, int rank, ReceiverOptions opt = {});
  ~BatchReceiver();
  BatchReceiver(const BatchReceiver&) = delete;
  BatchReceiver& operator=(const BatchReceiver&) = delete;

  // the next batch of `dataset` ("" = of any dataset), waiting up to timeout_ms (< 0: forever).
  // nullptr on timeout. The view (and its arrays) stays valid until next() is called again with
  // the same `dataset` argument, so a learner can hold one batch per dataset at once. Taking a
  // batch grants its loader one more credit. Throws NetError for a dataset it was not built for.
  const BatchView* next(std::string_view dataset, int timeout_ms);
  // processes pending hellos, heartbeats and batches (stashed per dataset) without taking one.
  void poll(int timeout_ms = 0);

  uint64_t batches() const { return batches_; }  // taken by the caller
  uint64_t bytes() const { return bytes_; }      // of taken batches
  const DropCounter& drops() const { return drops_; }
  std::vector<proto::PeerStatus> peers() { return health_.snapshot(); }  // loaders as last heard
  int alive_loaders() const { return health_.alive_count(); }
  size_t stashed() const;  // received, not yet taken (bounded by loaders x datasets x credits)
  uint64_t auth_refused() const { return gate_.refused(); }            // CURVE handshakes with keys not admitted
  uint64_t auth_refused_keys() const { return gate_.refused_keys(); }  // distinct such keys
  const ServerGate& gate() const { return gate_; }                     // its connection counts and refusals
  // a known sender name heard with a new restart nonce (a restarted loader; logged at info).
  uint64_t restarts() const { return nonces_.restarts(); }
  // pairs of processes found alive together under one sender name (two loaders with one id;
  // one MCIL_LOG(warn) per pair).
  uint64_t duplicate_ids() const { return nonces_.duplicates(); }
  const std::string& endpoint() const { return endpoint_; }  // as bound (tcp://host:* resolved)
  const std::vector<std::string>& datasets() const { return datasets_; }
  size_t max_batch() const { return max_batch_; }        // max_batch_bytes(cfg): larger frames are refused
  size_t connections() const { return routes_.size(); }  // connections tracked (each granted credit)

 private:
  // a loader connection (ROUTER routing id): when last heard, and the credit it holds per dataset
  // (granted and not yet spent by a batch received), by datasets_ index.
  struct Route {
    std::chrono::steady_clock::time_point last;
    std::vector<int> credit;
  };
  struct Item {
    std::unique_ptr<proto::Batch> batch;
    BatchView view;
    std::string routing_id;
    std::string sender;
    size_t bytes = 0;
  };
  bool recv_one();  // false when nothing was waiting
  void grant(const std::string& routing_id, const std::string* dataset);
  // tracks which process (restart nonce) speaks as `sender`; logs restarts and duplicate ids.
  void note_nonce(const std::string& sender, uint64_t nonce, int64_t pid, std::string_view host,
                  std::chrono::steady_clock::time_point now);
  const BatchView* take(std::string_view slot, size_t dataset_index);

  proto::Config cfg_;
  int rank_;
  std::string endpoint_;
  std::vector<std::string> datasets_;
  BatchLimits limits_;
  uint64_t hash_;
  zmq::context_t ctx_{1};
  ServerGate gate_;  // before router_: its ZAP handler must outlive the socket
  zmq::socket_t router_;
  EnvelopeHeader header_;
  proto::Credit credit_;
  DropCounter drops_;
  PeerTable health_;
  NonceTable nonces_;
  // connect, reconnect and restart lines: 30 a minute, so connection churn cannot flood the log
  LogLimiter connection_log_{30};
  size_t max_batch_ = 0;                              // max_batch_bytes(cfg_)
  std::map<std::string, Route, std::less<>> routes_;  // routing ids that got credit
  std::vector<std::deque<Item>> stash_;               // per dataset, in arrival order
  std::map<std::string, Item, std::less<>> slots_;    // handed out, per next() argument
  std::vector<std::unique_ptr<proto::Batch>> free_;
  size_t next_any_ = 0;
  uint64_t batches_ = 0, bytes_ = 0;
};

}  // namespace mcil::net
