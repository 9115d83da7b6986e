// a small command-line parser for mcil subcommands: --name value, --name=value, --flag,
// repeated --set a.b=c overrides, and positional arguments. unknown flags are errors.
#pragma once
#include <map>
#include <stdexcept>
#include <string>
#include <vector>

namespace mcil {

struct FlagError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

class Flags {
 public:
  // `command` and `summary` appear in --help.
  Flags(std::string command, std::string summary);

  // declare flags before parse(); `def` is the default shown in help.
  void add(const std::string& name, const std::string& def, const std::string& help);
  void add_bool(const std::string& name, const std::string& help);
  // --config NAME|PATH and repeated --set path=value (proto/config.h); on by default.
  void add_config_flags(const std::string& def = "cpu");

  // returns false if --help was given (help already printed); throws FlagError otherwise.
  bool parse(int argc, char** argv);

  std::string str(const std::string& name) const;
  int64_t i64(const std::string& name) const;
  double f64(const std::string& name) const;  // a finite number: "nan" and "inf" throw FlagError
  bool on(const std::string& name) const;
  bool given(const std::string& name) const;  // set on the command line (not just defaulted)
  const std::vector<std::string>& overrides() const { return sets_; }
  const std::vector<std::string>& positional() const { return pos_; }
  std::string help() const;

 private:
  struct Spec {
    std::string def, help;
    bool is_bool = false;
  };
  std::string command_, summary_;
  std::map<std::string, Spec> specs_;
  std::vector<std::string> order_;
  std::map<std::string, std::string> values_;
  std::vector<std::string> sets_, pos_;
  bool config_flags_ = false;
};

}  // namespace mcil
