#include "proto/config.h"

#include <google/protobuf/descriptor.h>
#include <google/protobuf/io/coded_stream.h>
#include <google/protobuf/io/tokenizer.h>
#include <google/protobuf/io/zero_copy_stream_impl_lite.h>
#include <google/protobuf/text_format.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <system_error>
#include <utility>

namespace mcil {

const std::vector<std::pair<std::string_view, std::string_view>>& embedded_configs();

namespace {

namespace pb = google::protobuf;

class Collector : public pb::io::ErrorCollector {
 public:
  explicit Collector(std::string_view origin) : origin_(origin) {}
  void AddError(int line, int column, const std::string& message) override {
    if (!first_.empty()) return;
    std::ostringstream os;
    os << origin_ << ":" << line + 1 << ":" << column + 1 << ": " << message;
    first_ = os.str();
  }
  void AddWarning(int, int, const std::string&) override {}
  const std::string& first() const { return first_; }

 private:
  std::string origin_;
  std::string first_;
};

std::string field_list(const pb::Descriptor* d) {
  std::string s;
  for (int i = 0; i < d->field_count(); ++i) {
    if (i) s += ", ";
    s += d->field(i)->name();
  }
  return s;
}

template <class T>
T parse_number(std::string_view path, std::string_view v) {
  std::string s(v);
  std::istringstream is(s);
  T x{};
  is >> x;
  if (is.fail() || !is.eof())
    throw ConfigError("config field '" + std::string(path) + "': '" + s + "' is not a valid number");
  return x;
}

bool parse_bool(std::string_view path, std::string_view v) {
  if (v == "true" || v == "1") return true;
  if (v == "false" || v == "0") return false;
  throw ConfigError("config field '" + std::string(path) + "': '" + std::string(v) + "' is not true/false");
}

void set_scalar(pb::Message* m, const pb::FieldDescriptor* f, std::string_view path, std::string_view v) {
  const pb::Reflection* r = m->GetReflection();
  const bool rep = f->is_repeated();
  switch (f->cpp_type()) {
#define MCIL_CASE(CT, T, Set, Add)           \
  case pb::FieldDescriptor::CT: {            \
    T x = parse_number<T>(path, v);          \
    rep ? r->Add(m, f, x) : r->Set(m, f, x); \
    break;                                   \
  }
    MCIL_CASE(CPPTYPE_INT32, int32_t, SetInt32, AddInt32)
    MCIL_CASE(CPPTYPE_INT64, int64_t, SetInt64, AddInt64)
    MCIL_CASE(CPPTYPE_UINT32, uint32_t, SetUInt32, AddUInt32)
    MCIL_CASE(CPPTYPE_UINT64, uint64_t, SetUInt64, AddUInt64)
    MCIL_CASE(CPPTYPE_FLOAT, float, SetFloat, AddFloat)
    MCIL_CASE(CPPTYPE_DOUBLE, double, SetDouble, AddDouble)
#undef MCIL_CASE
    case pb::FieldDescriptor::CPPTYPE_BOOL: {
      bool b = parse_bool(path, v);
      rep ? r->AddBool(m, f, b) : r->SetBool(m, f, b);
      break;
    }
    case pb::FieldDescriptor::CPPTYPE_STRING:
      rep ? r->AddString(m, f, std::string(v)) : r->SetString(m, f, std::string(v));
      break;
    case pb::FieldDescriptor::CPPTYPE_ENUM: {
      const pb::EnumValueDescriptor* e = f->enum_type()->FindValueByName(std::string(v));
      if (!e) throw ConfigError("config field '" + std::string(path) + "': unknown value '" + std::string(v) + "'");
      rep ? r->AddEnum(m, f, e) : r->SetEnum(m, f, e);
      break;
    }
    case pb::FieldDescriptor::CPPTYPE_MESSAGE:
      throw ConfigError("config field '" + std::string(path) + "' is a message; set one of its fields (" +
                        field_list(f->message_type()) + ")");
  }
}

[[noreturn]] void bad(const std::string& field, const std::string& why) {
  throw ConfigError("config field '" + field + "': " + why);
}

// value k of a repeated float/double field, or (k < 0) the singular field's value.
double number_at(const pb::Message& m, const pb::FieldDescriptor* f, int k) {
  const pb::Reflection* r = m.GetReflection();
  if (f->cpp_type() == pb::FieldDescriptor::CPPTYPE_FLOAT)
    return k < 0 ? r->GetFloat(m, f) : r->GetRepeatedFloat(m, f, k);
  return k < 0 ? r->GetDouble(m, f) : r->GetRepeatedDouble(m, f, k);
}

// every float and double field of `m`, nested and repeated ones too, holds a finite number: text
// format reads "nan" and "inf", and no field of the config means either.
void check_finite_fields(const pb::Message& m, const std::string& prefix) {
  const pb::Descriptor* d = m.GetDescriptor();
  const pb::Reflection* r = m.GetReflection();
  for (int i = 0; i < d->field_count(); ++i) {
    const pb::FieldDescriptor* f = d->field(i);
    const bool message = f->cpp_type() == pb::FieldDescriptor::CPPTYPE_MESSAGE;
    if (!message && f->cpp_type() != pb::FieldDescriptor::CPPTYPE_FLOAT &&
        f->cpp_type() != pb::FieldDescriptor::CPPTYPE_DOUBLE)
      continue;
    const int n = f->is_repeated() ? r->FieldSize(m, f) : 1;
    for (int k = 0; k < n; ++k) {
      const int at = f->is_repeated() ? k : -1;
      const std::string name = prefix + std::string(f->name()) + (at < 0 ? "" : "[" + std::to_string(k) + "]");
      if (message) {
        check_finite_fields(at < 0 ? r->GetMessage(m, f) : r->GetRepeatedMessage(m, f, k), name + ".");
      } else if (const double v = number_at(m, f, at); !std::isfinite(v)) {
        bad(name, "must be a finite number, got " + std::to_string(v));
      }
    }
  }
}

std::string embedded_name_list() {
  std::string names;
  for (auto& n : embedded_config_names()) names += (names.empty() ? "" : ", ") + n;
  return names;
}

// one config's text, before its base is merged.
struct ConfigSource {
  std::string text;
  std::string origin;  // how errors name it
  std::string key;     // identity for the base cycle check: "embedded:<name>" or the file's canonical path
  std::string dir;     // a file's directory, where its relative base paths start ("" for embedded configs)
};

// an embedded config's name, or a path (relative paths from `dir` when it is not empty). `what`
// opens the error when it is neither ("config 'x'", "base 'x' of y.pbtxt").
ConfigSource read_config_source(const std::string& name_or_path, const std::string& dir, const std::string& what) {
  for (auto& [n, t] : embedded_configs()) {
    if (n == name_or_path)
      return {std::string(t), "configs/" + std::string(n) + ".pbtxt (embedded)", "embedded:" + std::string(n), ""};
  }
  std::filesystem::path p(name_or_path);
  if (!dir.empty() && p.is_relative()) p = std::filesystem::path(dir) / p;
  std::ifstream in(p.string());
  if (!in)
    throw ConfigError(what + " is neither an embedded config (" + embedded_name_list() + ") nor a readable file");
  std::stringstream ss;
  ss << in.rdbuf();
  std::error_code ec;
  std::filesystem::path canon = std::filesystem::weakly_canonical(p, ec);
  if (ec) canon = p.lexically_normal();
  return {ss.str(), p.string(), canon.string(), p.parent_path().string()};
}

// clears in `base` every repeated field `child` sets, in every sub-message both hold, so that the
// MergeFrom after it replaces those lists instead of appending to them (Config.base).
void clear_replaced_lists(pb::Message& base, const pb::Message& child) {
  const pb::Descriptor* d = child.GetDescriptor();
  const pb::Reflection* rb = base.GetReflection();
  const pb::Reflection* rc = child.GetReflection();
  for (int i = 0; i < d->field_count(); ++i) {
    const pb::FieldDescriptor* f = d->field(i);
    if (f->is_repeated()) {
      if (rc->FieldSize(child, f) > 0) rb->ClearField(&base, f);
    } else if (f->cpp_type() == pb::FieldDescriptor::CPPTYPE_MESSAGE && rc->HasField(child, f) &&
               rb->HasField(base, f)) {
      clear_replaced_lists(*rb->MutableMessage(&base, f), rc->GetMessage(child, f));
    }
  }
}

// the config `name_or_path` with its bases merged (Config.base). `keys` / `origins`: the configs
// whose base is being resolved, outermost first (the cycle check and its message).
proto::Config resolve_config(const std::string& name_or_path, const std::string& dir, const std::string& what,
                             std::vector<std::string>& keys, std::vector<std::string>& origins) {
  const ConfigSource src = read_config_source(name_or_path, dir, what);
  for (size_t i = 0; i < keys.size(); ++i) {
    if (keys[i] != src.key) continue;
    std::string chain;
    for (size_t j = i; j < origins.size(); ++j) chain += origins[j] + " -> ";
    throw ConfigError("config base cycle: " + chain + src.origin + " (each config's base field names the next)");
  }
  proto::Config cfg = parse_config_text(src.text, src.origin);
  if (!cfg.has_base()) return cfg;
  if (cfg.base().empty())
    throw ConfigError(src.origin + ": base is empty (name an embedded config (" + embedded_name_list() +
                      ") or a .pbtxt file, or leave the field out)");
  keys.push_back(src.key);
  origins.push_back(src.origin);
  proto::Config merged =
      resolve_config(cfg.base(), src.dir, "base '" + cfg.base() + "' of " + src.origin, keys, origins);
  keys.pop_back();
  origins.pop_back();
  merge_config(merged, cfg);
  return merged;
}

}  // namespace

void merge_config(proto::Config& base, const proto::Config& child) {
  clear_replaced_lists(base, child);
  base.MergeFrom(child);
  base.clear_base();
}

std::vector<std::string> embedded_config_names() {
  std::vector<std::string> names;
  for (auto& [n, t] : embedded_configs()) names.emplace_back(n);
  return names;
}

proto::Config parse_config_text(std::string_view text, std::string_view origin) {
  proto::Config cfg;
  pb::TextFormat::Parser parser;
  Collector errors(origin);
  parser.RecordErrorsTo(&errors);
  if (!parser.ParseFromString(std::string(text), &cfg)) {
    throw ConfigError(errors.first().empty() ? std::string(origin) + ": cannot parse config" : errors.first());
  }
  return cfg;
}

proto::Config load_config(std::string_view name_or_path, const std::vector<std::string>& overrides) {
  const std::string n(name_or_path);
  std::vector<std::string> keys, origins;
  proto::Config cfg = resolve_config(n, "", "config '" + n + "'", keys, origins);
  for (const auto& o : overrides) apply_override(cfg, o);
  validate_config(cfg);
  return cfg;
}

void apply_override(proto::Config& cfg, std::string_view assignment) {
  const auto eq = assignment.find('=');
  if (eq == std::string_view::npos || eq == 0)
    throw ConfigError("override '" + std::string(assignment) + "' is not of the form path.to.field=value");
  const std::string path(assignment.substr(0, eq));
  const std::string_view value = assignment.substr(eq + 1);
  pb::Message* m = &cfg;
  size_t start = 0;
  std::string walked;
  while (true) {
    const size_t dot = path.find('.', start);
    const std::string name = path.substr(start, dot == std::string::npos ? std::string::npos : dot - start);
    const pb::Descriptor* d = m->GetDescriptor();
    const pb::FieldDescriptor* f = d->FindFieldByName(name);
    walked += (walked.empty() ? "" : ".") + name;
    if (!f)
      throw ConfigError("unknown config field '" + walked + "' (" +
                        (d == proto::Config::descriptor() ? std::string("top level") : std::string(d->name())) +
                        " has: " + field_list(d) + ")");
    if (dot == std::string::npos) {
      if (f->is_repeated()) {
        m->GetReflection()->ClearField(m, f);
        size_t s = 0;
        while (s <= value.size()) {
          size_t c = value.find(',', s);
          if (c == std::string_view::npos) c = value.size();
          if (c > s) set_scalar(m, f, path, value.substr(s, c - s));
          s = c + 1;
        }
      } else {
        set_scalar(m, f, path, value);
      }
      return;
    }
    if (f->cpp_type() != pb::FieldDescriptor::CPPTYPE_MESSAGE || f->is_repeated())
      throw ConfigError("config field '" + walked + "' has no sub-fields");
    m = m->GetReflection()->MutableMessage(m, f);
    start = dot + 1;
  }
}

void validate_config(const proto::Config& c) {
  if (c.has_base())
    bad("base", "'" + c.base() +
                    "' is not merged: load_config merges a config's base (name the config with "
                    "--config; --set cannot change the base)");
  check_finite_fields(c, "");
  const auto& s = c.sim();
  if (s.control_hz() <= 0 || s.control_hz() > 1000) bad("sim.control_hz", "must be in 1..1000");
  if (s.substeps() <= 0 || s.substeps() > 1000) bad("sim.substeps", "must be in 1..1000");
  if (s.image_size() < 16 || s.image_size() > 512) bad("sim.image_size", "must be in 16..512");
  const auto& co = c.collect();
  if (co.hours() <= 0) bad("collect.hours", "must be positive");
  if (co.actors() <= 0 || co.actors() > 256) bad("collect.actors", "must be in 1..256");
  if (co.mode() != "play" && co.mode() != "demos") bad("collect.mode", "must be \"play\" or \"demos\"");
  if (co.shard_steps() < 64) bad("collect.shard_steps", "must be at least 64");
  if (co.demos_per_task() <= 0) bad("collect.demos_per_task", "must be positive");
  if (!(co.noise_pos() >= 0 && co.noise_pos() <= 0.1)) bad("collect.noise_pos", "must be in [0, 0.1] m");
  if (!(co.noise_rot() >= 0 && co.noise_rot() <= 1)) bad("collect.noise_rot", "must be in [0, 1] rad");
  if (!(co.play_speed() >= 0.75 && co.play_speed() <= 2))
    bad("collect.play_speed", "must be in [0.75, 2] (actors/skills.h)");
  if (!(co.noise_corr() >= 0 && co.noise_corr() < 1)) bad("collect.noise_corr", "must be in [0, 1)");
  const auto& l = c.lang();
  if (l.encoder() != "scratch" && l.encoder() != "pretrained")
    bad("lang.encoder", "must be \"scratch\" or \"pretrained\"");
  // byte-level BPE (lang/tokenizer.h): padding, 256 byte ids and 32 oov-word buckets, then merges.
  if (l.vocab_size() < 289 || l.vocab_size() > 100000)
    bad("lang.vocab_size", "must be in 289..100000 (pad + 256 bytes + 32 oov buckets + merges)");
  const auto& m = c.model();
  if (m.obs() != "state" && m.obs() != "pixels") bad("model.obs", "must be \"state\" or \"pixels\"");
  for (auto [name, v] : {std::pair{"model.mlp_hidden", m.mlp_hidden()},
                         {"model.rnn_hidden", m.rnn_hidden()},
                         {"model.plan_dim", m.plan_dim()},
                         {"model.goal_dim", m.goal_dim()},
                         {"model.token_embed_dim", m.token_embed_dim()},
                         {"model.pretrained_dim", m.pretrained_dim()},
                         {"model.mixtures", m.mixtures()}}) {
    if (v <= 0 || v > 16384) bad(name, "must be in 1..16384");
  }
  if (m.posterior_hidden() < 0 || m.posterior_hidden() > 16384)
    bad("model.posterior_hidden", "must be in 0..16384 (0: model.rnn_hidden)");
  if (m.action_bins() < 2 || m.action_bins() > 65536) bad("model.action_bins", "must be in 2..65536");
  if (m.action_coding() != "relative" && m.action_coding() != "absolute")
    bad("model.action_coding", "must be relative or absolute");
  if (m.relative_range_size() != 0 && m.relative_range_size() != 8)
    bad("model.relative_range", "needs 8 values (or none for the defaults)");
  for (float r : m.relative_range())
    if (!(r > 0)) bad("model.relative_range", "values must be positive");
  if (m.policy() != "lstm" && m.policy() != "mlp") bad("model.policy", "must be \"lstm\" or \"mlp\"");
  if (m.control_stride() < 1 || m.control_stride() > 30) bad("model.control_stride", "must be in 1..30");
  if (m.action_residual() && m.action_coding() != "absolute")
    bad("model.action_residual", "needs model.action_coding absolute (relative coding already codes the motion)");
  for (auto [name, v] : {std::pair{"model.posterior_layers", m.posterior_layers()},
                         {"model.policy_layers", m.policy_layers()},
                         {"model.prior_layers", m.prior_layers()},
                         {"model.goal_layers", m.goal_layers()}}) {
    if (v < 1 || v > 8) bad(name, "must be in 1..8");
  }
  if (m.num_tasks() < 1 || m.num_tasks() > 100000) bad("model.num_tasks", "must be in 1..100000");
  if (m.vocab_size() < 0 || m.vocab_size() > 100000)
    bad("model.vocab_size", "must be in 0..100000 (0: lang.vocab_size)");
  if (!(m.beta() >= 0)) bad("model.beta", "must be >= 0");
  if (!(m.prior_plan_share() >= 0 && m.prior_plan_share() <= 1)) bad("model.prior_plan_share", "must be in [0, 1]");
  const auto& t = c.train();
  if (t.batch_sequences() <= 0) bad("train.batch_sequences", "must be positive");
  if (t.window_min() < 2) bad("train.window_min", "must be at least 2");
  if (t.window_max() < t.window_min()) bad("train.window_max", "must be >= train.window_min");
  if (!(t.lr() > 0)) bad("train.lr", "must be positive");
  if (!(t.grad_clip() >= 0)) bad("train.grad_clip", "must be >= 0 (0 disables clipping)");
  if (t.steps() <= 0) bad("train.steps", "must be positive");
  if (!(t.lr_decay_share() >= 0 && t.lr_decay_share() <= 1))
    bad("train.lr_decay_share", "must be in [0, 1] (0: constant lr)");
  if (!(t.lr_final() >= 0 && t.lr_final() <= 1)) bad("train.lr_final", "must be in [0, 1] (a fraction of train.lr)");
  if (!(t.ema_decay() >= 0 && t.ema_decay() < 1))
    bad("train.ema_decay", "must be in [0, 1) (0: no running average of the parameters)");
  if (t.minutes() < 0) bad("train.minutes", "must be >= 0");
  if (t.checkpoint_every() <= 0) bad("train.checkpoint_every", "must be positive");
  if (t.publish_every() <= 0) bad("train.publish_every", "must be positive");
  if (t.max_annotations() < 0)
    bad("train.max_annotations", "must be >= 0 (annotated windows the language datasets keep; 0: every one)");
  for (int i = 0; i < t.datasets_size(); ++i) {
    const auto& d = t.datasets(i);
    const std::string f = "train.datasets[" + std::to_string(i) + "]";
    if (d.name().empty()) bad(f + ".name", "is required");
    static const char* goals[] = {"state", "image", "lang_scratch", "lang_pretrained", "task_id"};
    bool ok = false;
    for (auto g : goals) ok |= d.goal() == g;
    if (!ok) bad(f + ".goal", "must be one of state, image, lang_scratch, lang_pretrained, task_id");
    if (!(d.label_balance() >= 0 && d.label_balance() <= 1)) bad(f + ".label_balance", "must be in [0, 1]");
    if (d.max_frames() < 0) bad(f + ".max_frames", "must be >= 0 (0: every frame)");
  }
  const auto& r = c.replay();
  if (r.annotate_windows() < 0) bad("replay.annotate_windows", "must be >= 0");
  if (!(r.annotate_share() > 0 && r.annotate_share() <= 1)) bad("replay.annotate_share", "must be in (0, 1]");
  if (r.loaders() <= 0 || r.loaders() > 256) bad("replay.loaders", "must be in 1..256");
  if (r.queue_batches() <= 0) bad("replay.queue_batches", "must be positive");
  const auto& n = c.net();
  for (auto [name, v] : {std::pair{"net.batch_endpoint", &n.batch_endpoint()},
                         {"net.params_endpoint", &n.params_endpoint()},
                         {"net.metrics_endpoint", &n.metrics_endpoint()},
                         {"net.results_endpoint", &n.results_endpoint()}}) {
    if (v->rfind("tcp://", 0) != 0 && v->rfind("ipc://", 0) != 0 && v->rfind("inproc://", 0) != 0)
      bad(name, "must be a ZeroMQ endpoint (tcp://host:port or ipc://path), got '" + *v + "'");
  }
  if (n.learner_ranks() < 1 || n.learner_ranks() > 1024) bad("net.learner_ranks", "must be in 1..1024");
  if (n.batch_credits() < 1 || n.batch_credits() > 1024) bad("net.batch_credits", "must be in 1..1024");
  if (n.heartbeat_ms() < 10 || n.heartbeat_ms() > 60000) bad("net.heartbeat_ms", "must be in 10..60000");
  if (n.peer_timeout_ms() <= n.heartbeat_ms()) bad("net.peer_timeout_ms", "must be larger than net.heartbeat_ms");
  if (n.max_connections() < 1 || n.max_connections() > 65536) bad("net.max_connections", "must be in 1..65536");
  if (n.max_message_mb() < 1 || n.max_message_mb() > 2047)
    bad("net.max_message_mb", "must be in 1..2047 (messages are parsed with 31-bit sizes)");
  const auto& e = c.eval();
  if (e.evaluators() <= 0 || e.evaluators() > 256) bad("eval.evaluators", "must be in 1..256");
  if (e.episodes_per_task() <= 0) bad("eval.episodes_per_task", "must be positive");
  if (e.stage_timeout_steps() <= 0) bad("eval.stage_timeout_steps", "must be positive");
  if (e.pause_steps() < 0) bad("eval.pause_steps", "must be >= 0");
  if (e.replan_every() <= 0) bad("eval.replan_every", "must be positive");
  if (!(e.plan_temperature() >= 0 && e.plan_temperature() <= 10)) bad("eval.plan_temperature", "must be in [0, 10]");
  if (e.chain_protocol() != "paper" && e.chain_protocol() != "continue")
    bad("eval.chain_protocol", "must be paper or continue, got '" + e.chain_protocol() + "'");
  if (e.weights() != "average" && e.weights() != "trained")
    bad("eval.weights", "must be average or trained, got '" + e.weights() + "'");
  for (int i = 0; i < e.chains_size(); ++i)
    if (e.chains(i) < 2 || e.chains(i) > 4) bad("eval.chains", "chain lengths must be 2, 3 or 4");
}

uint64_t config_hash(const proto::Config& c) {
  // fnv-1a over the deterministic serialization of the shape-defining parts.
  proto::Config shape;
  *shape.mutable_model() = c.model();
  shape.mutable_model()->clear_seed();
  *shape.mutable_lang() = c.lang();
  shape.mutable_lang()->clear_seed();
  shape.mutable_train()->set_window_min(c.train().window_min());
  shape.mutable_train()->set_window_max(c.train().window_max());
  // batches of another language subset are other data: a loader started with another
  // train.max_annotations is refused by the learner (left out at 0, so older hashes stay).
  if (c.train().max_annotations() != 0) {
    shape.mutable_train()->set_max_annotations(c.train().max_annotations());
    shape.mutable_train()->set_annotation_subset_seed(c.train().annotation_subset_seed());
  }
  std::string bytes;
  {
    pb::io::StringOutputStream raw(&bytes);
    pb::io::CodedOutputStream out(&raw);
    out.SetSerializationDeterministic(true);
    shape.SerializeToCodedStream(&out);
  }
  uint64_t h = 1469598103934665603ull;
  for (unsigned char ch : bytes) {
    h ^= ch;
    h *= 1099511628211ull;
  }
  return h;
}

std::string config_to_text(const proto::Config& cfg) {
  std::string s;
  pb::TextFormat::PrintToString(cfg, &s);
  return s;
}

}  // namespace mcil
