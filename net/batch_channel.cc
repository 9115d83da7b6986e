#include "net/batch_channel.h"

#include <unistd.h>

#include <algorithm>
#include <cstdio>

#include "common/log.h"
#include "net/socket_util.h"
#include "proto/config.h"

namespace mcil::net {

using Clock = std::chrono::steady_clock;

namespace {
int ms_until(Clock::time_point t, Clock::time_point now) {
  return static_cast<int>(std::max<int64_t>(0, std::chrono::duration_cast<std::chrono::milliseconds>(t - now).count()));
}
}  // namespace

std::string rank_endpoint(const std::string& base, int rank) {
  if (rank < 0) throw NetError("rank_endpoint: negative rank " + std::to_string(rank));
  if (base.rfind("tcp://", 0) == 0) {
    const size_t colon = base.rfind(':');
    if (colon == std::string::npos || colon < 6) throw NetError("endpoint '" + base + "' has no :port");
    int port = 0;
    try {
      size_t used = 0;
      port = std::stoi(base.substr(colon + 1), &used);
      if (used != base.size() - colon - 1) throw std::invalid_argument("trailing");
    } catch (const std::exception&) {
      throw NetError("endpoint '" + base + "': port is not a number");
    }
    if (port < 1 || port + rank > 65535)
      throw NetError("endpoint '" + base + "' + rank " + std::to_string(rank) + " leaves the port range 1..65535");
    return base.substr(0, colon + 1) + std::to_string(port + rank);
  }
  return rank == 0 ? base : base + "." + std::to_string(rank);
}

std::vector<std::string> dataset_names(const proto::Config& cfg) {
  std::vector<std::string> v;
  for (const auto& d : cfg.train().datasets()) v.push_back(d.name());
  return v;
}

// ---------------------------------------------------------------------------------------------
// BatchSender

BatchSender::BatchSender(const proto::Config& cfg, uint32_t loader_id, SenderOptions opt)
    : cfg_(cfg),
      id_(loader_id),
      opt_(std::move(opt)),
      nonce_(opt_.nonce != 0 ? opt_.nonce : process_nonce()),
      limits_(batch_limits(cfg)),
      drops_(opt_.role + "-" + std::to_string(loader_id)) {
  if (opt_.endpoints.empty())
    for (int r = 0; r < cfg.net().learner_ranks(); ++r)
      opt_.endpoints.push_back(rank_endpoint(cfg.net().batch_endpoint(), r));
  header_.config_hash = config_hash(cfg);
  header_.sender = opt_.role + "-" + std::to_string(loader_id);
  const int credits = cfg.net().batch_credits();
  const int datasets = std::max<int>(1, cfg.train().datasets_size());
  for (const auto& ep : opt_.endpoints) {
    Rank r{ep, zmq::socket_t(ctx_, zmq::socket_type::dealer), {}, false, {}};
    set_common_options(r.sock, cfg.net());
    // queue only on live connections, so a vanished rank fails the send and loses its credits.
    r.sock.set(zmq::sockopt::immediate, 1);
    r.sock.set(zmq::sockopt::sndhwm, credits * datasets + 16);
    // a rank sends only CREDIT here (net/README.md "Limits")
    r.sock.set(zmq::sockopt::maxmsgsize, zmq_max_message(kMaxControlBytes));
    curve_client(r.sock, cfg.net(), Channel::kBatch);  // a loader key; admitted by the rank's allow-list
    connect_or_throw(r.sock, ep, "batch sender");
    ranks_.push_back(std::move(r));
  }
  for (auto& r : ranks_) items_.push_back({r.sock.handle(), 0, ZMQ_POLLIN, 0});
  status_ = "starting";
  beat(Clock::now(), true);
}

BatchSender::~BatchSender() = default;

int BatchSender::credits(std::string_view dataset) const {
  int n = 0;
  for (const auto& r : ranks_) {
    auto it = r.credits.find(dataset);
    if (it != r.credits.end()) n += it->second;
  }
  return n;
}

void BatchSender::handle(Rank& r, int rank_index) {
  zmq::message_t m;
  while (r.sock.recv(m, zmq::recv_flags::dontwait)) {
    if (m.more()) {  // DEALER gets single frames from our ROUTER; drain anything else
      zmq::message_t rest;
      while (m.more() && r.sock.recv(rest, zmq::recv_flags::dontwait)) m.move(rest);
      drops_.add(Drop::kMalformed, "multi-frame message from " + r.endpoint);
      continue;
    }
    // the only kind a rank sends here is CREDIT: its size is checked before anything is read
    if (m.size() > kMaxControlBytes) {
      drops_.add(Drop::kTooLarge, "a message of " + std::to_string(m.size()) + " bytes from " + r.endpoint +
                                      " (a CREDIT is at most " + std::to_string(kMaxControlBytes) + " bytes)");
      continue;
    }
    EnvelopeView env;
    std::string what;
    Drop d = read_envelope(bytes_of(m), header_.config_hash, proto::CREDIT, &env, &what);
    if (d == Drop::kNone && !credit_.ParseFromArray(env.payload.data(), static_cast<int>(env.payload.size()))) {
      d = Drop::kPayload;
      what = "CREDIT from " + r.endpoint + " does not parse";
    }
    if (d == Drop::kNone && credit_.grants_size() > kMaxRepeated) {
      d = Drop::kShape;
      what = "CREDIT from " + r.endpoint + " with " + std::to_string(credit_.grants_size()) + " grants (at most " +
             std::to_string(kMaxRepeated) + ")";
    }
    if (d != Drop::kNone) {
      drops_.add(d, what);
      continue;
    }
    for (const auto& g : credit_.grants()) {
      // dataset names as check_batch takes them (1..64 bytes); at most kMaxRepeated of them per rank
      const bool known = r.credits.find(g.dataset()) != r.credits.end();
      if (g.n() < 1 || g.n() > (1 << 20) || g.dataset().empty() || g.dataset().size() > 64 ||
          (!known && r.credits.size() >= static_cast<size_t>(kMaxRepeated))) {
        drops_.add(Drop::kShape,
                   "credit grant of " + std::to_string(g.n()) + " for '" + cut_text(g.dataset(), kMaxNameBytes) + "'");
        continue;
      }
      auto it = r.credits.find(g.dataset());
      if (it == r.credits.end()) it = r.credits.emplace(g.dataset(), 0).first;
      it->second += g.n();
      if (!r.ever_credited)
        MCIL_LOG(info) << header_.sender << ": learner rank " << rank_index << " at " << r.endpoint
                       << " granted credit";
      r.ever_credited = true;
    }
  }
}

bool BatchSender::send_msg(Rank& r, zmq::message_t& msg) {
  try {
    return r.sock.send(msg, zmq::send_flags::dontwait).has_value();
  } catch (const zmq::error_t& e) {
    MCIL_LOG(warn) << header_.sender << ": send to " << r.endpoint << " failed: " << e.what();
    return false;
  }
}

void BatchSender::beat(Clock::time_point now, bool force) {
  for (auto& r : ranks_) {
    if (!force && now < r.next_beat) continue;
    // until a rank has answered, knock often so a new or restarted learner grants credit quickly.
    const int period = r.ever_credited ? cfg_.net().heartbeat_ms() : std::min(50, cfg_.net().heartbeat_ms());
    r.next_beat = now + std::chrono::milliseconds(period);
    zmq::message_t m;
    if (!r.ever_credited) {
      proto::Hello h;
      h.set_role(opt_.role);
      h.set_id(id_);
      h.set_pid(getpid());
      h.set_host(host_name());
      h.set_started_unix_ms(unix_ms());
      h.set_nonce(nonce_);
      for (const auto& d : opt_.datasets) h.add_datasets(d);
      m = make_message(header_, proto::HELLO, h);
    } else {
      proto::Heartbeat hb;
      hb.set_role(opt_.role);
      hb.set_id(id_);
      hb.set_unix_ms(unix_ms());
      hb.set_status(status_);
      hb.set_sent(sent_);
      hb.set_nonce(nonce_);
      m = make_message(header_, proto::HEARTBEAT, hb);
    }
    send_msg(r, m);  // not connected yet: dropped (immediate), the next beat tries again
  }
}

void BatchSender::poll(int timeout_ms) {
  const auto now = Clock::now();
  beat(now, false);
  poll_items(items_.data(), items_.size(), std::max(0, timeout_ms));
  for (size_t i = 0; i < ranks_.size(); ++i)
    if (items_[i].revents & ZMQ_POLLIN) handle(ranks_[i], static_cast<int>(i));
}

int BatchSender::send(const BatchView& b, int timeout_ms) {
  const std::string err = check_batch(b, limits_);
  if (!err.empty()) throw NetError(header_.sender + ": refusing to send a bad batch: " + err);
  batch_to_proto(b, &scratch_);
  scratch_.set_loader_id(id_);
  scratch_.set_loader_nonce(nonce_);
  zmq::message_t msg = make_message(header_, proto::BATCH, scratch_);
  const auto start = Clock::now();
  const auto deadline = start + std::chrono::milliseconds(std::max(0, timeout_ms));
  bool waited = false;
  while (true) {
    for (size_t i = 0; i < ranks_.size(); ++i) handle(ranks_[i], static_cast<int>(i));
    for (size_t k = 0; k < ranks_.size(); ++k) {
      const size_t ri = (next_rank_ + k) % ranks_.size();
      Rank& r = ranks_[ri];
      auto it = r.credits.find(b.dataset);
      if (it == r.credits.end() || it->second <= 0) continue;
      if (send_msg(r, msg)) {
        --it->second;
        next_rank_ = ri + 1;
        ++sent_;
        if (waited) blocked_s_ += std::chrono::duration<double>(Clock::now() - start).count();
        status_ = "sending";
        return static_cast<int>(ri);
      }
      // the connection is gone: its credits died with it; a new learner grants afresh.
      MCIL_LOG(warn) << header_.sender << ": learner rank " << ri << " at " << r.endpoint
                     << " went away; dropping its credits";
      r.credits.clear();
      r.ever_credited = false;
    }
    waited = true;
    status_ = "waiting for credit (" + std::string(b.dataset) + ")";
    auto now = Clock::now();
    if (now - last_wait_warn_ > std::chrono::seconds(10) && now - start > std::chrono::seconds(10)) {
      last_wait_warn_ = now;
      std::string eps;
      for (const auto& r : ranks_) eps += (eps.empty() ? "" : ", ") + r.endpoint;
      MCIL_LOG(warn) << header_.sender << ": no credit for '" << b.dataset << "' for "
                     << std::chrono::duration_cast<std::chrono::seconds>(now - start).count() << " s from " << eps
                     << " (learner not running, slow, or refusing us: its log says why; `mcil config --hash` must "
                        "match on both sides)";
    }
    beat(now, false);
    if (timeout_ms >= 0 && now >= deadline) {
      blocked_s_ += std::chrono::duration<double>(now - start).count();
      return -1;
    }
    auto next = now + std::chrono::milliseconds(cfg_.net().heartbeat_ms());
    for (auto& r : ranks_) next = std::min(next, r.next_beat);
    if (timeout_ms >= 0) next = std::min(next, deadline);
    poll_items(items_.data(), items_.size(), std::max(1, ms_until(next, now)));
  }
}

// ---------------------------------------------------------------------------------------------
// BatchReceiver

BatchReceiver::BatchReceiver(const proto::Config& cfg, int rank, ReceiverOptions opt)
    : cfg_(cfg),
      rank_(rank),
      endpoint_(opt.endpoint.empty() ? rank_endpoint(cfg.net().batch_endpoint(), rank) : opt.endpoint),
      datasets_(opt.datasets.empty() ? dataset_names(cfg) : opt.datasets),
      limits_(batch_limits(cfg)),
      hash_(config_hash(cfg)),
      gate_(ctx_, cfg.net(), {Channel::kBatch}),
      router_(ctx_, zmq::socket_type::router),
      drops_("learner rank " + std::to_string(rank) + " batches"),
      health_(cfg.net().peer_timeout_ms()),
      // a restart's last in-flight messages are drained right after the new process's first;
      // two processes alive together keep being heard, once a heartbeat.
      nonces_(std::chrono::milliseconds(std::max(1000, 2 * cfg.net().heartbeat_ms())),
              10 * std::chrono::milliseconds(cfg.net().peer_timeout_ms())),
      max_batch_(max_batch_bytes(cfg)) {
  if (datasets_.empty()) throw NetError("batch receiver: no datasets to receive (train.datasets is empty)");
  header_.config_hash = hash_;
  header_.sender = "learner-" + std::to_string(rank);
  set_common_options(router_, cfg.net());
  // per connection: what the credits allow plus room for hellos/heartbeats; a sender that ignores
  // credits is held back by TCP, not by our memory.
  router_.set(zmq::sockopt::rcvhwm, cfg.net().batch_credits() * static_cast<int>(datasets_.size()) + 64);
  // nothing legitimate here is larger than a batch: ZeroMQ refuses (and disconnects) well past it
  router_.set(zmq::sockopt::maxmsgsize, zmq_max_message(max_batch_));
  gate_.apply(router_, Channel::kBatch);  // admits loader keys only
  bind_or_throw(router_, endpoint_, "batch receiver");
  endpoint_ = router_.get(zmq::sockopt::last_endpoint);  // the real port when bound to tcp://host:*
  stash_.resize(datasets_.size());
  credit_.set_rank(rank_);
}

BatchReceiver::~BatchReceiver() = default;

size_t BatchReceiver::stashed() const {
  size_t n = 0;
  for (const auto& q : stash_) n += q.size();
  return n;
}

void BatchReceiver::grant(const std::string& routing_id, const std::string* dataset) {
  auto route = routes_.find(routing_id);
  credit_.clear_grants();
  const int n = dataset ? 1 : cfg_.net().batch_credits();
  for (size_t i = 0; i < datasets_.size(); ++i) {
    if (dataset && datasets_[i] != *dataset) continue;
    auto* g = credit_.add_grants();
    g->set_dataset(datasets_[i]);
    g->set_n(n);
    if (route != routes_.end()) route->second.credit[i] += n;  // what its batches may spend
  }
  zmq::message_t id(routing_id.data(), routing_id.size());
  zmq::message_t m = make_message(header_, proto::CREDIT, credit_);
  // a peer that is gone is silently skipped by the ROUTER.
  if (router_.send(id, zmq::send_flags::sndmore | zmq::send_flags::dontwait))
    router_.send(m, zmq::send_flags::dontwait);
}

bool BatchReceiver::recv_one() {
  zmq::message_t id, body;
  if (!router_.recv(id, zmq::recv_flags::dontwait)) return false;
  if (!id.more()) {
    drops_.add(Drop::kMalformed, "a frame without body");
    return true;
  }
  (void)router_.recv(body);  // frames of one message arrive together
  if (body.more()) {
    zmq::message_t rest;
    do (void)router_.recv(rest);
    while (rest.more());
    drops_.add(Drop::kMalformed, "more than one frame from a peer (an mcil envelope is one frame)");
    return true;
  }
  // sizes before parsing (net/README.md "Limits"): no message here is larger than a batch, checked
  // before the envelope is read; then the kind's own limit, before its payload is parsed.
  if (body.size() > max_batch_) {
    drops_.add(Drop::kTooLarge, "a message of " + std::to_string(body.size()) +
                                    " bytes, larger than the largest batch of this config (" +
                                    std::to_string(max_batch_) + " bytes)");
    return true;
  }
  EnvelopeView env;
  std::string what;
  Drop d = read_envelope(bytes_of(body), hash_, proto::KIND_UNKNOWN, &env, &what);
  if (d == Drop::kNone)
    d = check_size(body.size(), env.kind == static_cast<uint32_t>(proto::BATCH) ? max_batch_ : kMaxControlBytes,
                   env.kind, env.sender, &what);
  if (d != Drop::kNone) {
    drops_.add(d, what);
    return true;
  }
  const auto now = Clock::now();
  const std::string sender = cut_text(env.sender, kMaxNameBytes);
  // bounded tables: a new name past PeerTable::kMaxPeers live ones, or a new connection past
  // kMaxConnections live ones, is refused before it is given anything.
  if (!health_.admit(sender, now)) {
    drops_.add(Drop::kPeers, "a message from a new sender '" + sender + "': " + std::to_string(PeerTable::kMaxPeers) +
                                 " senders, all alive, are known already");
    return true;
  }
  std::string rid(static_cast<const char*>(id.data()), id.size());
  auto route = routes_.find(rid);
  if (route == routes_.end()) {
    // forget connections silent for long (dead loaders), so restarts do not grow the table; when
    // it is full, also those silent for a peer timeout (dead by PeerTable's measure).
    const auto timeout = std::chrono::milliseconds(cfg_.net().peer_timeout_ms());
    for (auto it = routes_.begin(); it != routes_.end();)
      it = now - it->second.last > 10 * timeout ? routes_.erase(it) : ++it;
    if (routes_.size() >= kMaxConnections)
      for (auto it = routes_.begin(); it != routes_.end();)
        it = now - it->second.last > timeout ? routes_.erase(it) : ++it;
    if (routes_.size() >= kMaxConnections) {
      drops_.add(Drop::kPeers, "a new connection from '" + sender + "': " + std::to_string(kMaxConnections) +
                                   " connections, all alive, hold credit already");
      return true;
    }
  }
  const bool new_name = health_.heard(sender, now);
  if (route == routes_.end()) {
    // a loader we have not granted yet (new, restarted, or we restarted): full credit.
    if (connection_log_.allow(now))
      MCIL_LOG(info) << "learner rank " << rank_ << ": " << sender << (new_name ? " connected" : " reconnected")
                     << ", granting " << cfg_.net().batch_credits() << " credits per dataset"
                     << connection_log_.held_back();
    Route r;
    r.last = now;
    r.credit.assign(datasets_.size(), 0);
    route = routes_.emplace(rid, std::move(r)).first;
    grant(rid, nullptr);
  } else {
    route->second.last = now;
  }
  const void* p = env.payload.data();
  const int n = static_cast<int>(env.payload.size());
  switch (env.kind) {
    case proto::HELLO: {
      proto::Hello h;
      if (!h.ParseFromArray(p, n)) {
        drops_.add(Drop::kPayload, "HELLO from " + sender + " does not parse");
      } else if (h.datasets_size() > kMaxRepeated) {
        drops_.add(Drop::kShape, "HELLO from " + sender + " names " + std::to_string(h.datasets_size()) +
                                     " datasets (at most " + std::to_string(kMaxRepeated) + ")");
      } else {
        health_.describe(sender, h.role(), h.id());
        note_nonce(sender, h.nonce(), h.pid(), h.host(), now);
      }
      return true;
    }
    case proto::HEARTBEAT: {
      proto::Heartbeat h;
      if (h.ParseFromArray(p, n)) {
        health_.describe(sender, h.role(), h.id());
        note_nonce(sender, h.nonce(), 0, "", now);
      } else {
        drops_.add(Drop::kPayload, "HEARTBEAT from " + sender + " does not parse");
      }
      return true;
    }
    case proto::BATCH: {
      // credit is enforced on receipt: a connection holding no credit at all is dropped before its
      // batch is parsed, one holding none for the batch's dataset once the dataset is known.
      int held = 0;
      for (int c : route->second.credit) held += c;
      if (held <= 0) {
        drops_.add(Drop::kCredit,
                   "BATCH from " + sender + ", which holds no credit (it sent past what it was granted)");
        return true;
      }
      Item it;
      if (!free_.empty()) {
        it.batch = std::move(free_.back());
        free_.pop_back();
      } else {
        it.batch = std::make_unique<proto::Batch>();
      }
      d = Drop::kNone;
      if (!it.batch->ParseFromArray(p, n)) {
        d = Drop::kPayload;
        what = "BATCH from " + sender + " does not parse as a Batch";
      } else {
        note_nonce(sender, it.batch->loader_nonce(), 0, "", now);
        d = batch_from_proto(*it.batch, limits_, &it.view, &what);
      }
      // the dataset it names (also when it is bad otherwise: the loader spent a credit of it)
      const size_t di = std::find(datasets_.begin(), datasets_.end(), it.batch->dataset()) - datasets_.begin();
      if (d == Drop::kNone && di == datasets_.size()) {
        d = Drop::kDataset;
        what = "batch of dataset '" + cut_text(it.batch->dataset(), 64) + "' from " + sender +
               "; this rank takes only the train.datasets of its config";
      }
      bool spent = false;
      if (di < datasets_.size()) {
        int& c = route->second.credit[di];
        if (c <= 0) {
          d = Drop::kCredit;
          what = "BATCH of '" + datasets_[di] + "' from " + sender + ", which holds no credit for it";
        } else {
          --c;
          spent = true;
        }
      }
      if (d != Drop::kNone) {
        drops_.add(d, what);
        // a bad batch spent a credit of a dataset we take; give it back, so a misbehaving loader
        // is logged (here) rather than silently starved.
        if (spent) grant(rid, &datasets_[di]);
        free_.push_back(std::move(it.batch));
        return true;
      }
      it.routing_id = std::move(rid);
      it.sender = sender;
      it.bytes = body.size();
      stash_[di].push_back(std::move(it));
      return true;
    }
    default:
      drops_.add(Drop::kKind, proto::MessageKind_Name(static_cast<proto::MessageKind>(env.kind)) + " from " + sender +
                                  " on the batch socket");
      return true;
  }
}

void BatchReceiver::note_nonce(const std::string& sender, uint64_t nonce, int64_t pid, std::string_view host,
                               Clock::time_point now) {
  NonceTable::Process self, other;
  const NonceTable::Event ev = nonces_.heard(sender, nonce, pid, host, now, &self, &other);
  auto who = [](const NonceTable::Process& p) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(p.nonce));
    std::string s = std::string("nonce ") + buf;
    if (p.pid != 0) s += ", pid " + std::to_string(p.pid);
    if (!p.host.empty()) s += " on " + p.host;
    return s;
  };
  if (ev == NonceTable::Event::kRestart && connection_log_.allow(now))
    MCIL_LOG(info) << "learner rank " << rank_ << ": " << sender << " restarted (" << who(self)
                   << "; before: " << who(other) << "): a new process, whose batches come from a new sampling stream"
                   << connection_log_.held_back();
  else if (ev == NonceTable::Event::kDuplicate)
    MCIL_LOG(warn) << "learner rank " << rank_ << ": two processes send as " << sender << " at once (" << who(other)
                   << ", and " << who(self) << "): give every loader its own --loader-id (their batches are "
                   << "still taken; the pair is reported once)";
}

const BatchView* BatchReceiver::take(std::string_view slot_name, size_t di) {
  auto slot = slots_.find(slot_name);
  if (slot == slots_.end()) slot = slots_.emplace(std::string(slot_name), Item{}).first;
  if (slot->second.batch) free_.push_back(std::move(slot->second.batch));
  slot->second = std::move(stash_[di].front());
  stash_[di].pop_front();
  Item& it = slot->second;
  it.view.sender = it.sender;  // the string moved; re-point
  if (routes_.count(it.routing_id)) grant(it.routing_id, &datasets_[di]);
  ++batches_;
  bytes_ += it.bytes;
  return &it.view;
}

void BatchReceiver::poll(int timeout_ms) {
  zmq::pollitem_t item{router_.handle(), 0, ZMQ_POLLIN, 0};
  poll_items(&item, 1, std::max(0, timeout_ms));
  for (int i = 0; i < 1024 && recv_one(); ++i) {
  }
}

const BatchView* BatchReceiver::next(std::string_view dataset, int timeout_ms) {
  size_t want = datasets_.size();  // any
  if (!dataset.empty()) {
    want = std::find(datasets_.begin(), datasets_.end(), dataset) - datasets_.begin();
    if (want == datasets_.size())
      throw NetError("batch receiver: asked for dataset '" + std::string(dataset) +
                     "', which is not among the datasets it takes");
  }
  // the previous batch of this slot goes back to the pool now: the caller is done with it.
  auto slot = slots_.find(dataset);
  if (slot != slots_.end() && slot->second.batch) free_.push_back(std::move(slot->second.batch));
  const auto deadline = Clock::now() + std::chrono::milliseconds(std::max(0, timeout_ms));
  zmq::pollitem_t item{router_.handle(), 0, ZMQ_POLLIN, 0};
  while (true) {
    for (int i = 0; i < 1024 && recv_one(); ++i) {
    }
    if (want < datasets_.size()) {
      if (!stash_[want].empty()) return take(dataset, want);
    } else {
      for (size_t k = 0; k < datasets_.size(); ++k) {
        const size_t j = (next_any_ + k) % datasets_.size();
        if (stash_[j].empty()) continue;
        next_any_ = j + 1;
        return take(dataset, j);
      }
    }
    const auto now = Clock::now();
    if (timeout_ms >= 0 && now >= deadline) return nullptr;
    const int wait = timeout_ms < 0 ? 100 : std::min(100, ms_until(deadline, now));
    poll_items(&item, 1, std::max(1, wait));
  }
}

}  // namespace mcil::net
