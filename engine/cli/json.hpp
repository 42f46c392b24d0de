// A minimal JSON value for the command line's records: null, bool, integer, double,
// string, array and object (keys keep their insertion order, so records read in the
// order the contract lists them). Non-finite doubles are written as null: JSON has no
// NaN, and a reader that meets "NaN" fails on the whole file.
#pragma once

#include <cstdint>
#include <ostream>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

namespace surfalign::cli {

class Json {
 public:
  enum class Kind { Null, Bool, Int, Double, String, Array, Object };

  Json() = default;
  Json(std::nullptr_t) {}
  Json(bool b) : kind_(Kind::Bool), int_(b) {}
  template <typename T, typename std::enable_if_t<std::is_integral_v<T> &&
                                                  !std::is_same_v<T, bool>, int> = 0>
  Json(T i) : kind_(Kind::Int), int_(static_cast<int64_t>(i)) {}
  Json(double d) : kind_(Kind::Double), double_(d) {}
  Json(const char* s) : kind_(Kind::String), string_(s) {}
  Json(std::string s) : kind_(Kind::String), string_(std::move(s)) {}

  static Json array() { Json j; j.kind_ = Kind::Array; return j; }
  static Json object() { Json j; j.kind_ = Kind::Object; return j; }
  // An array of doubles, the common case (coordinates, vectors).
  template <typename It>
  static Json numbers(It first, It last) {
    Json j = array();
    for (; first != last; ++first) j.push(Json(*first));
    return j;
  }

  Kind kind() const { return kind_; }
  // Appends to an array; returns *this so calls chain.
  Json& push(Json value);
  // Sets a key of an object (replacing an earlier value of the same key).
  Json& set(const std::string& key, Json value);
  size_t size() const { return kind_ == Kind::Object ? members_.size() : items_.size(); }

  // indent < 0: one line. Otherwise objects and arrays of containers break lines,
  // arrays of scalars (a point, a short list) stay on one line.
  void write(std::ostream& out, int indent = 2) const;
  std::string dump(int indent = 2) const;

 private:
  void write_at(std::ostream& out, int indent, int depth) const;
  bool is_container() const { return kind_ == Kind::Array || kind_ == Kind::Object; }

  Kind kind_ = Kind::Null;
  int64_t int_ = 0;
  double double_ = 0.0;
  std::string string_;
  std::vector<Json> items_;
  std::vector<std::pair<std::string, Json>> members_;
};

// The JSON form of a string (quotes included): ", \ and control characters escaped,
// bytes that are not valid UTF-8 replaced by U+FFFD, so any file name gives valid JSON.
std::string json_quote(const std::string& s);
// Shortest text that reads back as the same double; "null" for NaN and infinities.
std::string json_number(double d);

}  // namespace surfalign::cli
