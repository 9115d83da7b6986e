// loading, overriding and validating mcil configs (proto/config.proto).
#pragma once
#include <cstdint>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include "proto/config.pb.h"

namespace mcil {

// a config problem; the message names the file/field and what was wrong.
struct ConfigError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// names of the configs compiled into the binary ("cpu", "paper", ...).
std::vector<std::string> embedded_config_names();

// parses text-format config; `origin` names the source in error messages. Merges no base
// (a config with `base` set is refused by validate_config: load it with load_config).
proto::Config parse_config_text(std::string_view text, std::string_view origin);

// `name_or_path`: an embedded config name, or a path to a .pbtxt file. Its `base` (and theirs,
// recursively) is loaded the same way and the config merged over it (merge_config); a base
// cycle, an empty or unknown base is a ConfigError naming the configs. Overrides are then
// applied: "path.to.field=value" (repeated scalars take comma-separated values, an empty value
// clears the list). Validates the result, which has no base (config_to_text gives all of it).
proto::Config load_config(std::string_view name_or_path, const std::vector<std::string>& overrides = {});

// `child` over `base` (proto/config.proto, Config.base): protobuf MergeFrom, except that each
// repeated field `child` sets (train.datasets, model.relative_range, eval.chains, ...) replaces
// the base's list instead of being appended to it. Clears base.base.
void merge_config(proto::Config& base, const proto::Config& child);

// applies one "a.b.c=value" override; unknown fields and unparsable values throw ConfigError.
void apply_override(proto::Config& cfg, std::string_view assignment);

// range and consistency checks; throws ConfigError naming the field.
void validate_config(const proto::Config& cfg);

// stable hash of the parts of the config that change tensor shapes or message meaning
// (model, lang, window sizes, the language subset of train.max_annotations). Messages between
// processes carry it; mismatches are refused.
uint64_t config_hash(const proto::Config& cfg);

// the config as text format (for logs and run directories).
std::string config_to_text(const proto::Config& cfg);

}  // namespace mcil
