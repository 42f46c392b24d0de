#include "json.hpp"

#include <charconv>
#include <cmath>
#include <sstream>
#include <stdexcept>

namespace surfalign::cli {

Json& Json::push(Json value) {
  if (kind_ == Kind::Null) kind_ = Kind::Array;
  if (kind_ != Kind::Array) throw std::logic_error("Json::push on a non-array");
  items_.push_back(std::move(value));
  return *this;
}

Json& Json::set(const std::string& key, Json value) {
  if (kind_ == Kind::Null) kind_ = Kind::Object;
  if (kind_ != Kind::Object) throw std::logic_error("Json::set on a non-object");
  for (auto& m : members_)
    if (m.first == key) {
      m.second = std::move(value);
      return *this;
    }
  members_.emplace_back(key, std::move(value));
  return *this;
}

std::string json_number(double d) {
  if (!std::isfinite(d)) return "null";
  char buf[32];
  auto res = std::to_chars(buf, buf + sizeof buf, d);  // shortest round-trip form
  std::string text(buf, res.ptr);
  // "60" would read back as an integer in Python; a double stays a double.
  if (text.find_first_of(".e") == std::string::npos) text += ".0";
  return text;
}

namespace {

// Length of the valid UTF-8 sequence starting at s[i], or 0 if it is not valid.
size_t utf8_length(const std::string& s, size_t i) {
  const auto c = static_cast<unsigned char>(s[i]);
  size_t n;
  uint32_t cp;
  if (c < 0x80) return 1;
  if ((c >> 5) == 0x6) { n = 2; cp = c & 0x1f; }
  else if ((c >> 4) == 0xe) { n = 3; cp = c & 0x0f; }
  else if ((c >> 3) == 0x1e) { n = 4; cp = c & 0x07; }
  else return 0;
  if (i + n > s.size()) return 0;
  for (size_t k = 1; k < n; ++k) {
    const auto b = static_cast<unsigned char>(s[i + k]);
    if ((b >> 6) != 0x2) return 0;
    cp = (cp << 6) | (b & 0x3f);
  }
  // Overlong forms, surrogates and values past U+10FFFF are not valid UTF-8.
  static const uint32_t min_cp[5] = {0, 0, 0x80, 0x800, 0x10000};
  if (cp < min_cp[n] || cp > 0x10ffff || (cp >= 0xd800 && cp <= 0xdfff)) return 0;
  return n;
}

}  // namespace

std::string json_quote(const std::string& s) {
  std::string out;
  out.reserve(s.size() + 2);
  out += '"';
  for (size_t i = 0; i < s.size();) {
    const auto c = static_cast<unsigned char>(s[i]);
    switch (c) {
      case '"': out += "\\\""; ++i; continue;
      case '\\': out += "\\\\"; ++i; continue;
      case '\b': out += "\\b"; ++i; continue;
      case '\f': out += "\\f"; ++i; continue;
      case '\n': out += "\\n"; ++i; continue;
      case '\r': out += "\\r"; ++i; continue;
      case '\t': out += "\\t"; ++i; continue;
      default: break;
    }
    if (c < 0x20) {
      static const char hex[] = "0123456789abcdef";
      out += "\\u00";
      out += hex[c >> 4];
      out += hex[c & 0xf];
      ++i;
      continue;
    }
    const size_t n = utf8_length(s, i);
    if (n == 0) {
      out += "\xef\xbf\xbd";  // U+FFFD
      ++i;
    } else {
      out.append(s, i, n);
      i += n;
    }
  }
  out += '"';
  return out;
}

void Json::write_at(std::ostream& out, int indent, int depth) const {
  switch (kind_) {
    case Kind::Null: out << "null"; return;
    case Kind::Bool: out << (int_ ? "true" : "false"); return;
    case Kind::Int: out << int_; return;
    case Kind::Double: out << json_number(double_); return;
    case Kind::String: out << json_quote(string_); return;
    default: break;
  }
  const bool is_object = kind_ == Kind::Object;
  const size_t n = size();
  if (n == 0) {
    out << (is_object ? "{}" : "[]");
    return;
  }
  bool flat = indent < 0;
  if (!flat && !is_object) {
    flat = true;
    for (const auto& item : items_) flat = flat && !item.is_container();
  }
  const std::string pad = flat ? "" : "\n" + std::string(indent * (depth + 1), ' ');
  out << (is_object ? '{' : '[');
  for (size_t i = 0; i < n; ++i) {
    if (i) out << (flat ? ", " : ",");
    out << pad;
    if (is_object) {
      out << json_quote(members_[i].first) << ": ";
      members_[i].second.write_at(out, indent, depth + 1);
    } else {
      items_[i].write_at(out, indent, depth + 1);
    }
  }
  if (!flat) out << "\n" << std::string(indent * depth, ' ');
  out << (is_object ? '}' : ']');
}

void Json::write(std::ostream& out, int indent) const {
  write_at(out, indent, 0);
}

std::string Json::dump(int indent) const {
  std::ostringstream out;
  write(out, indent);
  return out.str();
}

}  // namespace surfalign::cli
