#include "net/wire.h"

#include <google/protobuf/io/coded_stream.h>
#include <google/protobuf/wire_format_lite.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <climits>
#include <cmath>
#include <cstring>
#include <mutex>
#include <random>

#include "common/log.h"

namespace mcil::net {

namespace pb = google::protobuf;
using pb::internal::WireFormatLite;
using pb::io::CodedOutputStream;

const char* drop_name(Drop d) {
  switch (d) {
    case Drop::kNone:
      return "none";
    case Drop::kMalformed:
      return "malformed";
    case Drop::kVersion:
      return "wrong_version";
    case Drop::kConfigHash:
      return "wrong_config_hash";
    case Drop::kKind:
      return "wrong_kind";
    case Drop::kPayload:
      return "bad_payload";
    case Drop::kShape:
      return "bad_shape";
    case Drop::kDataset:
      return "unknown_dataset";
    case Drop::kTooLarge:
      return "too_large";
    case Drop::kCredit:
      return "no_credit";
    case Drop::kPeers:
      return "too_many_peers";
    case Drop::kCount:
      break;
  }
  return "?";
}

void DropCounter::add(Drop d, std::string_view what) {
  const int i = static_cast<int>(d);
  if (i <= 0 || i >= static_cast<int>(Drop::kCount)) return;
  ++counts_[i];
  const auto now = std::chrono::steady_clock::now();
  // one line per reason per second; the rest are counted and reported with the next line.
  if (counts_[i] > 1 && now - last_log_[i] < std::chrono::seconds(1)) {
    ++suppressed_[i];
    return;
  }
  last_log_[i] = now;
  MCIL_LOG(warn) << where_ << ": dropped message (" << drop_name(d) << "): " << cut_text(what, kMaxLogBytes)
                 << (suppressed_[i] ? " (+" + std::to_string(suppressed_[i]) + " more since last report)" : "")
                 << " [total " << drop_name(d) << ": " << counts_[i] << "]";
  suppressed_[i] = 0;
}

std::string cut_text(std::string_view s, size_t max) {
  if (max < 4) max = 4;
  if (s.size() <= max) return std::string(s);
  return std::string(s.substr(0, max - 3)) + "...";
}

size_t max_batch_bytes(const proto::Config& cfg) {
  const BatchLimits lim = batch_limits(cfg);
  const uint64_t B = static_cast<uint64_t>(std::max(1, cfg.train().batch_sequences()));
  const uint64_t T = static_cast<uint64_t>(std::max(1, lim.max_t));
  const uint64_t HW3 = uint64_t(std::max(0, lim.image_size)) * uint64_t(std::max(0, lim.image_size)) * 3;
  // per frame: the larger observation (pixels + proprio, or the state) and the action bins
  const uint64_t frame = std::max<uint64_t>(HW3 + 4 * kProprioDim, 4 * kStateDim) + kActionDim;
  // per sequence: its length, and the largest goal of any kind
  const uint64_t goal =
      std::max({uint64_t{4} * kStateDim, HW3 + 4 * kProprioDim, uint64_t{4} * uint64_t(std::max(0, lim.max_tokens)) + 4,
                uint64_t{4} * uint64_t(std::max(0, lim.embed_dim)), uint64_t{4}});
  const uint64_t bytes = B * (4 + T * frame + goal) + (uint64_t{64} << 10);
  const uint64_t cap = static_cast<uint64_t>(std::max(1, cfg.net().max_message_mb())) << 20;
  return static_cast<size_t>(std::min(bytes, cap));
}

size_t max_message_bytes(const proto::Config& cfg, uint32_t kind) {
  if (kind == static_cast<uint32_t>(proto::BATCH)) return max_batch_bytes(cfg);
  if (kind == static_cast<uint32_t>(proto::PARAMS))
    return static_cast<size_t>(std::max(1, cfg.net().max_message_mb())) << 20;
  return kMaxControlBytes;
}

Drop check_size(size_t frame_bytes, size_t limit, uint32_t kind, std::string_view sender, std::string* what) {
  if (frame_bytes <= limit) return Drop::kNone;
  const std::string name = proto::MessageKind_IsValid(static_cast<int>(kind))
                               ? proto::MessageKind_Name(static_cast<proto::MessageKind>(kind))
                               : "message of kind " + std::to_string(kind);
  *what = name + " of " + std::to_string(frame_bytes) + " bytes from '" + cut_text(sender, kMaxNameBytes) +
          "' is larger than its limit of " + std::to_string(limit) + " bytes (net/README.md \"Limits\")";
  return Drop::kTooLarge;
}

uint64_t DropCounter::total() const {
  uint64_t t = 0;
  for (auto c : counts_) t += c;
  return t;
}

// envelope field numbers (proto/messages.proto Envelope); the round-trip test parses our output
// with protobuf itself, so these cannot drift silently.
namespace {
constexpr int kFVersion = 1, kFHash = 2, kFSender = 3, kFSeq = 4, kFKind = 5, kFPayload = 6;
constexpr size_t kTag = 1;  // every tag above is one byte
}  // namespace

size_t envelope_size_raw(const EnvelopeHeader& h, proto::MessageKind kind, size_t payload_size) {
  return kTag + CodedOutputStream::VarintSize32(kWireVersion) + kTag + 8 + kTag +
         CodedOutputStream::VarintSize64(h.sender.size()) + h.sender.size() + kTag +
         CodedOutputStream::VarintSize64(h.seq) + kTag + CodedOutputStream::VarintSize32(static_cast<uint32_t>(kind)) +
         kTag + CodedOutputStream::VarintSize64(payload_size) + payload_size;
}

uint8_t* write_envelope_header(const EnvelopeHeader& h, proto::MessageKind kind, size_t payload_size, uint8_t* p) {
  p = WireFormatLite::WriteUInt32ToArray(kFVersion, kWireVersion, p);
  p = WireFormatLite::WriteFixed64ToArray(kFHash, h.config_hash, p);
  p = WireFormatLite::WriteStringToArray(kFSender, h.sender, p);
  p = WireFormatLite::WriteUInt64ToArray(kFSeq, h.seq, p);
  p = WireFormatLite::WriteEnumToArray(kFKind, kind, p);
  p = WireFormatLite::WriteTagToArray(kFPayload, WireFormatLite::WIRETYPE_LENGTH_DELIMITED, p);
  return CodedOutputStream::WriteVarint64ToArray(payload_size, p);
}

EnvelopeSizes envelope_sizes(const EnvelopeHeader& h, proto::MessageKind kind, const pb::MessageLite& payload) {
  EnvelopeSizes s;
  s.payload = payload.ByteSizeLong();
  s.total = envelope_size_raw(h, kind, s.payload);
  return s;
}

void write_envelope(const EnvelopeHeader& h, proto::MessageKind kind, const pb::MessageLite& payload,
                    const EnvelopeSizes& sizes, uint8_t* dst) {
  uint8_t* p = write_envelope_header(h, kind, sizes.payload, dst);
  p = payload.SerializeWithCachedSizesToArray(p);
  if (static_cast<size_t>(p - dst) != sizes.total)
    throw NetError("write_envelope: payload changed between envelope_sizes and write_envelope");
}

std::string encode_envelope(const EnvelopeHeader& h, proto::MessageKind kind, const pb::MessageLite& payload) {
  const EnvelopeSizes s = envelope_sizes(h, kind, payload);
  std::string out(s.total, '\0');
  write_envelope(h, kind, payload, s, reinterpret_cast<uint8_t*>(out.data()));
  return out;
}

Drop read_envelope(std::span<const uint8_t> bytes, uint64_t expect_hash, proto::MessageKind expect_kind,
                   EnvelopeView* out, std::string* what) {
  *out = EnvelopeView{};
  if (bytes.size() > static_cast<size_t>(INT_MAX)) {
    *what = "message of " + std::to_string(bytes.size()) + " bytes is larger than 2 GiB";
    return Drop::kMalformed;
  }
  pb::io::CodedInputStream in(bytes.data(), static_cast<int>(bytes.size()));
  bool have_version = false, have_kind = false, have_payload = false;
  auto bad = [&](const char* why) {
    *what = std::string("not an mcil envelope: ") + why + " (" + std::to_string(bytes.size()) + " bytes)";
    return Drop::kMalformed;
  };
  // a length-delimited field as a view into `bytes`.
  auto read_span = [&](std::span<const uint8_t>* s) {
    uint64_t len = 0;
    if (!in.ReadVarint64(&len)) return false;
    const int pos = in.CurrentPosition();
    if (len > bytes.size() - static_cast<size_t>(pos)) return false;
    *s = bytes.subspan(static_cast<size_t>(pos), static_cast<size_t>(len));
    return in.Skip(static_cast<int>(len));
  };
  while (true) {
    const uint32_t tag = in.ReadTag();
    if (tag == 0) {
      if (in.CurrentPosition() != static_cast<int>(bytes.size())) return bad("bad field tag");
      break;
    }
    const int field = static_cast<int>(WireFormatLite::GetTagFieldNumber(tag));
    const auto wt = WireFormatLite::GetTagWireType(tag);
    uint64_t v = 0;
    std::span<const uint8_t> s;
    if (field == kFVersion && wt == WireFormatLite::WIRETYPE_VARINT) {
      if (!in.ReadVarint64(&v)) return bad("truncated version");
      out->version = static_cast<uint32_t>(v);
      have_version = true;
    } else if (field == kFHash && wt == WireFormatLite::WIRETYPE_FIXED64) {
      if (!in.ReadLittleEndian64(&out->config_hash)) return bad("truncated config hash");
    } else if (field == kFSender && wt == WireFormatLite::WIRETYPE_LENGTH_DELIMITED) {
      if (!read_span(&s)) return bad("truncated sender");
      out->sender = std::string_view(reinterpret_cast<const char*>(s.data()), s.size());
    } else if (field == kFSeq && wt == WireFormatLite::WIRETYPE_VARINT) {
      if (!in.ReadVarint64(&out->seq)) return bad("truncated seq");
    } else if (field == kFKind && wt == WireFormatLite::WIRETYPE_VARINT) {
      if (!in.ReadVarint64(&v)) return bad("truncated kind");
      out->kind = static_cast<uint32_t>(v);
      have_kind = true;
    } else if (field == kFPayload && wt == WireFormatLite::WIRETYPE_LENGTH_DELIMITED) {
      if (!read_span(&s)) return bad("truncated payload");
      out->payload = s;
      have_payload = true;
    } else {
      // unknown fields are skipped (a newer minor addition); broken ones end the parse.
      if (field == 0 || !WireFormatLite::SkipField(&in, tag)) return bad("bad or truncated field");
    }
  }
  if (!have_version || !have_kind || !have_payload) return bad("missing version, kind or payload");
  if (out->version != kWireVersion) {
    *what = "wire version " + std::to_string(out->version) + " from '" + cut_text(out->sender, kMaxNameBytes) +
            "', this build speaks version " + std::to_string(kWireVersion) + " (rebuild one side)";
    return Drop::kVersion;
  }
  if (out->config_hash != expect_hash) {
    char buf[96];
    std::snprintf(buf, sizeof buf, "config hash %016llx, expected %016llx",
                  static_cast<unsigned long long>(out->config_hash), static_cast<unsigned long long>(expect_hash));
    *what = std::string(buf) + " from '" + cut_text(out->sender, kMaxNameBytes) +
            "' (it runs another model/lang/window config; `mcil config --hash` on both)";
    return Drop::kConfigHash;
  }
  if (!proto::MessageKind_IsValid(static_cast<int>(out->kind)) || out->kind == proto::KIND_UNKNOWN ||
      (expect_kind != proto::KIND_UNKNOWN && out->kind != static_cast<uint32_t>(expect_kind))) {
    *what = "message kind " + std::to_string(out->kind) + " from '" + cut_text(out->sender, kMaxNameBytes) +
            "' on a socket for " +
            (expect_kind == proto::KIND_UNKNOWN ? std::string("any known kind") : proto::MessageKind_Name(expect_kind));
    return Drop::kKind;
  }
  return Drop::kNone;
}

BatchLimits batch_limits(const proto::Config& cfg) {
  BatchLimits l;
  l.max_b = std::max(4096, cfg.train().batch_sequences());
  l.max_t = cfg.train().window_max();
  l.image_size = cfg.sim().image_size();
  l.embed_dim = cfg.model().pretrained_dim();
  l.vocab_size = cfg.lang().vocab_size();
  l.action_bins = std::min(256, cfg.model().action_bins());
  return l;
}

proto::GoalKind goal_kind_from_name(std::string_view n) {
  if (n == "state") return proto::GOAL_STATE;
  if (n == "image") return proto::GOAL_IMAGE;
  if (n == "lang_scratch") return proto::GOAL_LANG_TOKENS;
  if (n == "lang_pretrained") return proto::GOAL_LANG_EMBEDDING;
  if (n == "task_id") return proto::GOAL_TASK_ID;
  return proto::GOAL_UNKNOWN;
}

const char* goal_kind_name(proto::GoalKind g) {
  switch (g) {
    case proto::GOAL_STATE:
      return "state";
    case proto::GOAL_IMAGE:
      return "image";
    case proto::GOAL_LANG_TOKENS:
      return "lang_scratch";
    case proto::GOAL_LANG_EMBEDDING:
      return "lang_pretrained";
    case proto::GOAL_TASK_ID:
      return "task_id";
    default:
      return "unknown";
  }
}

namespace {

template <class T>
std::string size_msg(const char* name, std::span<const T> s, int64_t want, const char* formula) {
  return std::string(name) + " has " + std::to_string(s.size()) + " elements, expected " + formula + " = " +
         std::to_string(want);
}

template <class T>
bool all_finite(std::span<const T> s) {
  for (T x : s)
    if (!std::isfinite(x)) return false;
  return true;
}

}  // namespace

std::string check_batch(const BatchView& v, const BatchLimits& lim) {
  if (v.dataset.empty() || v.dataset.size() > 64) return "dataset name must be 1..64 characters";
  if (v.B < 1 || v.B > lim.max_b) return "B = " + std::to_string(v.B) + " not in 1.." + std::to_string(lim.max_b);
  if (v.T < 1 || v.T > lim.max_t)
    return "T = " + std::to_string(v.T) + " not in 1.." + std::to_string(lim.max_t) + " (train.window_max)";
  const int64_t B = v.B, T = v.T, BT = B * T;
  if (static_cast<int64_t>(v.lengths.size()) != B) return size_msg("lengths", v.lengths, B, "B");
  for (int32_t l : v.lengths)
    if (l < 1 || l > v.T) return "lengths has " + std::to_string(l) + ", not in 1..T = " + std::to_string(v.T);
  auto image_ok = [&]() { return v.H == lim.image_size && v.W == lim.image_size; };
  const int64_t HW3 = int64_t{v.H} * v.W * 3;
  switch (v.obs) {
    case proto::OBS_STATE:
      if (static_cast<int64_t>(v.states.size()) != BT * kStateDim)
        return size_msg("states", v.states, BT * kStateDim, "B*T*19");
      if (!v.pixels.empty() || !v.proprio.empty()) return "state batch carries pixels/proprio";
      if (!all_finite(v.states)) return "states has a NaN or infinity";
      break;
    case proto::OBS_PIXELS:
      if (!image_ok())
        return "image " + std::to_string(v.H) + "x" + std::to_string(v.W) + ", expected " +
               std::to_string(lim.image_size) + "x" + std::to_string(lim.image_size) + " (sim.image_size)";
      if (static_cast<int64_t>(v.pixels.size()) != BT * HW3) return size_msg("pixels", v.pixels, BT * HW3, "B*T*H*W*3");
      if (static_cast<int64_t>(v.proprio.size()) != BT * kProprioDim)
        return size_msg("proprio", v.proprio, BT * kProprioDim, "B*T*8");
      if (!v.states.empty()) return "pixel batch carries states";
      if (!all_finite(v.proprio)) return "proprio has a NaN or infinity";
      break;
    default:
      return "unknown observation kind " + std::to_string(static_cast<int>(v.obs));
  }
  if (static_cast<int64_t>(v.actions.size()) != BT * kActionDim)
    return size_msg("actions", v.actions, BT * kActionDim, "B*T*8");
  for (uint8_t a : v.actions)
    if (a >= lim.action_bins)
      return "action bin " + std::to_string(a) + " >= model.action_bins " + std::to_string(lim.action_bins);
  // goal fields other than the goal kind's must be empty, so a mislabeled batch is caught.
  const bool gs = !v.goal_state.empty(), gi = !v.goal_image.empty() || !v.goal_proprio.empty(),
             gt = !v.tokens.empty() || !v.token_lengths.empty(), ge = !v.embeddings.empty(), gk = !v.task_ids.empty();
  auto only = [&](bool mine) { return int{gs} + gi + gt + ge + gk == int{mine}; };
  switch (v.goal) {
    case proto::GOAL_STATE:
      if (!only(gs)) return "state-goal batch carries another goal field";
      if (static_cast<int64_t>(v.goal_state.size()) != B * kStateDim)
        return size_msg("goal_state", v.goal_state, B * kStateDim, "B*19");
      if (!all_finite(v.goal_state)) return "goal_state has a NaN or infinity";
      break;
    case proto::GOAL_IMAGE:
      if (!only(gi)) return "image-goal batch carries another goal field";
      if (!image_ok())
        return "goal image " + std::to_string(v.H) + "x" + std::to_string(v.W) + ", expected " +
               std::to_string(lim.image_size) + " square (sim.image_size)";
      if (static_cast<int64_t>(v.goal_image.size()) != B * HW3)
        return size_msg("goal_image", v.goal_image, B * HW3, "B*H*W*3");
      if (!v.goal_proprio.empty() && static_cast<int64_t>(v.goal_proprio.size()) != B * kProprioDim)
        return size_msg("goal_proprio", v.goal_proprio, B * kProprioDim, "B*8 (or empty)");
      if (!all_finite(v.goal_proprio)) return "goal_proprio has a NaN or infinity";
      break;
    case proto::GOAL_LANG_TOKENS:
      if (!only(gt)) return "token-goal batch carries another goal field";
      if (v.L < 1 || v.L > lim.max_tokens)
        return "L = " + std::to_string(v.L) + " not in 1.." + std::to_string(lim.max_tokens);
      if (static_cast<int64_t>(v.tokens.size()) != B * v.L) return size_msg("tokens", v.tokens, B * v.L, "B*L");
      if (static_cast<int64_t>(v.token_lengths.size()) != B) return size_msg("token_lengths", v.token_lengths, B, "B");
      for (int32_t n : v.token_lengths)
        if (n < 0 || n > v.L)
          return "token_lengths has " + std::to_string(n) + ", not in 0..L = " + std::to_string(v.L);
      for (int32_t id : v.tokens)
        if (id < 0 || id >= lim.vocab_size)
          return "token id " + std::to_string(id) +
                 " not in 0..lang.vocab_size-1 = " + std::to_string(lim.vocab_size - 1);
      break;
    case proto::GOAL_LANG_EMBEDDING:
      if (!only(ge)) return "embedding-goal batch carries another goal field";
      if (v.E != lim.embed_dim)
        return "E = " + std::to_string(v.E) + ", expected model.pretrained_dim = " + std::to_string(lim.embed_dim);
      if (static_cast<int64_t>(v.embeddings.size()) != B * v.E)
        return size_msg("embeddings", v.embeddings, B * v.E, "B*E");
      if (!all_finite(v.embeddings)) return "embeddings has a NaN or infinity";
      break;
    case proto::GOAL_TASK_ID:
      if (!only(gk)) return "task-id batch carries another goal field";
      if (static_cast<int64_t>(v.task_ids.size()) != B) return size_msg("task_ids", v.task_ids, B, "B");
      for (int32_t k : v.task_ids)
        if (k < 0 || k >= kTaskCount) return "task id " + std::to_string(k) + " not in 0..17";
      break;
    default:
      return "unknown goal kind " + std::to_string(static_cast<int>(v.goal));
  }
  return "";
}

namespace {

template <class T>
void set_bytes(std::span<const T> s, std::string* dst) {
  dst->assign(reinterpret_cast<const char*>(s.data()), s.size_bytes());
}

// a bytes field as a typed span; false if its size is not a whole number of T or misaligned.
template <class T>
bool as_span(const std::string& s, std::span<const T>* out) {
  if (s.size() % sizeof(T) != 0 || reinterpret_cast<uintptr_t>(s.data()) % alignof(T) != 0) return false;
  *out = std::span<const T>(reinterpret_cast<const T*>(s.data()), s.size() / sizeof(T));
  return true;
}

}  // namespace

void batch_to_proto(const BatchView& v, proto::Batch* o) {
  o->set_dataset(v.dataset.data(), v.dataset.size());
  o->set_goal(v.goal);
  o->set_obs(v.obs);
  o->set_b(v.B);
  o->set_t(v.T);
  o->set_height(v.H);
  o->set_width(v.W);
  set_bytes(v.lengths, o->mutable_lengths());
  set_bytes(v.states, o->mutable_states());
  set_bytes(v.pixels, o->mutable_pixels());
  set_bytes(v.proprio, o->mutable_proprio());
  set_bytes(v.actions, o->mutable_actions());
  set_bytes(v.goal_state, o->mutable_goal_state());
  set_bytes(v.goal_image, o->mutable_goal_image());
  set_bytes(v.goal_proprio, o->mutable_goal_proprio());
  o->set_token_len(v.L);
  set_bytes(v.tokens, o->mutable_tokens());
  set_bytes(v.token_lengths, o->mutable_token_lengths());
  o->set_embed_dim(v.E);
  set_bytes(v.embeddings, o->mutable_embeddings());
  set_bytes(v.task_ids, o->mutable_task_ids());
  o->set_loader_id(v.loader_id);
  o->set_loader_seed(v.loader_seed);
  o->set_batch_index(v.batch_index);
  o->set_loader_nonce(v.loader_nonce);
}

Drop batch_from_proto(const proto::Batch& b, const BatchLimits& lim, BatchView* v, std::string* what) {
  *v = BatchView{};
  v->dataset = b.dataset();
  v->goal = b.goal();
  v->obs = b.obs();
  v->B = b.b();
  v->T = b.t();
  v->H = b.height();
  v->W = b.width();
  v->L = b.token_len();
  v->E = b.embed_dim();
  v->loader_id = b.loader_id();
  v->loader_seed = b.loader_seed();
  v->batch_index = b.batch_index();
  v->loader_nonce = b.loader_nonce();
  const char* bad = nullptr;
  if (!as_span(b.lengths(), &v->lengths))
    bad = "lengths";
  else if (!as_span(b.states(), &v->states))
    bad = "states";
  else if (!as_span(b.pixels(), &v->pixels))
    bad = "pixels";
  else if (!as_span(b.proprio(), &v->proprio))
    bad = "proprio";
  else if (!as_span(b.actions(), &v->actions))
    bad = "actions";
  else if (!as_span(b.goal_state(), &v->goal_state))
    bad = "goal_state";
  else if (!as_span(b.goal_image(), &v->goal_image))
    bad = "goal_image";
  else if (!as_span(b.goal_proprio(), &v->goal_proprio))
    bad = "goal_proprio";
  else if (!as_span(b.tokens(), &v->tokens))
    bad = "tokens";
  else if (!as_span(b.token_lengths(), &v->token_lengths))
    bad = "token_lengths";
  else if (!as_span(b.embeddings(), &v->embeddings))
    bad = "embeddings";
  else if (!as_span(b.task_ids(), &v->task_ids))
    bad = "task_ids";
  if (bad) {
    *what = std::string("batch field ") + bad + " is not a whole number of elements";
    return Drop::kShape;
  }
  std::string err = check_batch(*v, lim);
  if (!err.empty()) {
    *what = "batch '" + std::string(v->dataset.substr(0, 64)) + "' from loader " + std::to_string(v->loader_id) + ": " +
            err;
    return Drop::kShape;
  }
  return Drop::kNone;
}

Drop decode_batch(std::span<const uint8_t> bytes, uint64_t expect_hash, const BatchLimits& lim, proto::Batch* scratch,
                  BatchView* out, std::string* what) {
  EnvelopeView env;
  Drop d = read_envelope(bytes, expect_hash, proto::BATCH, &env, what);
  if (d != Drop::kNone) return d;
  if (!scratch->ParseFromArray(env.payload.data(), static_cast<int>(env.payload.size()))) {
    *what = "payload of BATCH from '" + cut_text(env.sender, kMaxNameBytes) + "' does not parse as a Batch";
    return Drop::kPayload;
  }
  d = batch_from_proto(*scratch, lim, out, what);
  out->sender = env.sender;
  return d;
}

std::string host_name() {
  char buf[256] = {0};
  if (gethostname(buf, sizeof buf - 1) != 0) return "unknown";
  return buf;
}

int64_t unix_ms() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::system_clock::now().time_since_epoch())
      .count();
}

uint64_t process_nonce() {
  static std::mutex mu;
  static pid_t owner = 0;  // the process the nonce was drawn in
  static uint64_t nonce = 0;
  std::lock_guard<std::mutex> lock(mu);
  const pid_t pid = ::getpid();
  if (owner != pid || nonce == 0) {
    std::random_device rd;
    uint64_t x = (uint64_t(rd()) << 32) ^ uint64_t(rd());
    x ^= uint64_t(pid) * 0x9e3779b97f4a7c15ull;
    x ^= uint64_t(std::chrono::steady_clock::now().time_since_epoch().count()) * 0xbf58476d1ce4e5b9ull;
    x ^= uint64_t(std::chrono::system_clock::now().time_since_epoch().count());
    // splitmix64 finalizer: every input bit reaches every output bit
    x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ull;
    x = (x ^ (x >> 27)) * 0x94d049bb133111ebull;
    x ^= x >> 31;
    nonce = x == 0 ? 1 : x;
    owner = pid;
  }
  return nonce;
}

}  // namespace mcil::net
