#include "pipeline/npy.h"

#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>

#include "sim/base/error.h"
#include "sim/base/files.h"

namespace codiff::pipeline {

namespace {

// The elements are copied as the host's floats: only a little-endian host reads '<' data so.
static_assert(__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__, "the .npy reader assumes little endian");

constexpr char kMagic[] = "\x93NUMPY";
constexpr std::size_t kMagicSize = 6;

// The header dict, as far as a .npy file of floats needs it.
struct Header {
  std::string descr;
  bool fortran_order = false;
  std::vector<std::size_t> shape;
  bool has_descr = false, has_order = false, has_shape = false;
};

// A cursor over the header's Python literal; every failure names the file and what was expected.
class HeaderParser {
 public:
  HeaderParser(const std::string& text, const std::string& name) : text_(text), name_(name) {}

  Header Parse() {
    Header h;
    Expect('{');
    while (Peek() != '}') {
      const std::string key = String("a key");
      Expect(':');
      if (key == "descr") {
        if (Peek() != '\'' && Peek() != '"') Fail("'descr'", "a dtype string such as '<f4'");
        h.descr = String("'descr'"), h.has_descr = true;
      } else if (key == "fortran_order") {
        h.fortran_order = Boolean(), h.has_order = true;
      } else if (key == "shape") {
        h.shape = Shape(), h.has_shape = true;
      } else {
        throw MakeError(name_, ": .npy header: unknown key '", key,
                        "' (expected descr, fortran_order, shape)");
      }
      if (Peek() == ',') ++pos_;
    }
    ++pos_;
    if (!h.has_descr || !h.has_order || !h.has_shape) {
      throw MakeError(name_, ": .npy header: expected the keys descr, fortran_order and shape");
    }
    return h;
  }

 private:
  char Peek() {
    while (pos_ < text_.size() && text_[pos_] != '\0' &&
           std::strchr(" \t\r\n", text_[pos_]) != nullptr) {
      ++pos_;
    }
    if (pos_ >= text_.size()) Fail("the header", "a dict closed by '}'");
    return text_[pos_];
  }
  void Expect(char c) {
    if (Peek() != c) Fail("the header", std::string("'") + c + "'");
    ++pos_;
  }
  [[noreturn]] void Fail(const std::string& field, const std::string& expected) const {
    throw MakeError(name_, ": .npy header: ", field, ": expected ", expected, " at byte ", pos_);
  }
  std::string String(const std::string& field) {
    const char quote = Peek();
    if (quote != '\'' && quote != '"') Fail(field, "a quoted string");
    const std::size_t end = text_.find(quote, pos_ + 1);
    if (end == std::string::npos) Fail(field, "a closing quote");
    std::string s = text_.substr(pos_ + 1, end - pos_ - 1);
    pos_ = end + 1;
    return s;
  }
  bool Boolean() {
    Peek();
    for (const auto& [word, value] : {std::pair{"True", true}, std::pair{"False", false}}) {
      const std::size_t n = std::strlen(word);
      if (text_.compare(pos_, n, word) == 0) {
        pos_ += n;
        return value;
      }
    }
    Fail("'fortran_order'", "True or False");
  }
  std::vector<std::size_t> Shape() {
    Expect('(');
    std::vector<std::size_t> shape;
    while (Peek() != ')') {
      std::size_t n = 0;
      const std::size_t start = pos_;
      while (pos_ < text_.size() && text_[pos_] >= '0' && text_[pos_] <= '9') {
        if (n > std::numeric_limits<std::size_t>::max() / 10 - 9) Fail("'shape'", "sizes that fit");
        n = n * 10 + static_cast<std::size_t>(text_[pos_++] - '0');
      }
      if (pos_ == start) Fail("'shape'", "a tuple of whole numbers such as (3, 8, 3)");
      shape.push_back(n);
      if (Peek() == ',') ++pos_;
    }
    ++pos_;
    return shape;
  }

  const std::string& text_;
  const std::string& name_;
  std::size_t pos_ = 0;
};

// The header's text and where the data starts, from the magic, version and length fields.
std::string HeaderText(const std::string& bytes, const std::string& name, std::size_t* data_start) {
  if (bytes.size() < kMagicSize || bytes.compare(0, kMagicSize, kMagic, kMagicSize) != 0) {
    throw MakeError(name, ": not a .npy file (expected the magic \\x93NUMPY at its start)");
  }
  if (bytes.size() < kMagicSize + 2) throw MakeError(name, ": .npy file truncated in its version");
  const int major = static_cast<unsigned char>(bytes[6]);
  const int minor = static_cast<unsigned char>(bytes[7]);
  if (major < 1 || major > 3 || minor != 0) {
    throw MakeError(name, ": .npy version ", major, ".", minor, ": expected 1.0, 2.0 or 3.0");
  }
  const std::size_t width = major == 1 ? 2 : 4;
  if (bytes.size() < 8 + width) throw MakeError(name, ": .npy file truncated in its header length");
  std::size_t length = 0;
  for (std::size_t i = 0; i < width; ++i) {
    length |= static_cast<std::size_t>(static_cast<unsigned char>(bytes[8 + i])) << (8 * i);
  }
  *data_start = 8 + width + length;
  if (bytes.size() < *data_start) {
    throw MakeError(name, ": .npy file truncated in its header (", length, " bytes announced, ",
                    bytes.size() - 8 - width, " there)");
  }
  return bytes.substr(8 + width, length);
}

}  // namespace

std::string NpyArray::ShapeText() const {
  std::string text = "(";
  for (std::size_t i = 0; i < shape.size(); ++i) {
    text += (i > 0 ? ", " : "") + std::to_string(shape[i]);
  }
  return text + (shape.size() == 1 ? ",)" : ")");
}

NpyArray ParseNpy(const std::string& bytes, const std::string& name) {
  std::size_t data_start = 0;
  const std::string text = HeaderText(bytes, name, &data_start);
  const Header header = HeaderParser(text, name).Parse();
  if (header.descr != "<f4" && header.descr != "<f8") {
    throw MakeError(name, ": .npy field 'descr': '", header.descr,
                    "': expected '<f4' or '<f8' (little-endian float32 or float64)");
  }
  if (header.fortran_order) {
    throw MakeError(name, ": .npy field 'fortran_order': True: expected False (C order)");
  }
  NpyArray array;
  array.shape = header.shape;
  array.descr = header.descr;
  std::size_t count = 1;
  for (const std::size_t n : header.shape) {
    if (n != 0 && count > std::numeric_limits<std::size_t>::max() / 8 / n) {
      throw MakeError(name, ": .npy field 'shape': ", array.ShapeText(), " is too large");
    }
    count *= n;
  }
  const std::size_t item = header.descr == "<f4" ? 4 : 8;
  const std::size_t have = bytes.size() - data_start;
  if (have != count * item) {
    throw MakeError(name, ": .npy data of ", have, " bytes: expected ", count * item, " (shape ",
                    array.ShapeText(), " of ", header.descr, ")",
                    have < count * item ? ": the file is truncated" : "");
  }
  array.data.resize(count);
  const char* p = bytes.data() + data_start;
  for (std::size_t i = 0; i < count; ++i, p += item) {
    if (item == 4) {
      float f;
      std::memcpy(&f, p, 4);
      array.data[i] = f;
    } else {
      std::memcpy(&array.data[i], p, 8);
    }
  }
  return array;
}

NpyArray ReadNpy(const std::string& path) { return ParseNpy(ReadFileOrThrow(path), path); }

void RequireShape(const NpyArray& array, const std::vector<long long>& expected,
                  const std::string& what, const std::string& name) {
  bool ok = array.shape.size() == expected.size();
  for (std::size_t i = 0; ok && i < expected.size(); ++i) {
    ok = expected[i] < 0 || array.shape[i] == static_cast<std::size_t>(expected[i]);
  }
  if (!ok) throw MakeError(name, ": shape ", array.ShapeText(), ": expected ", what);
}

void RequireFinite(const NpyArray& array, const std::string& name) {
  for (std::size_t i = 0; i < array.data.size(); ++i) {
    if (std::isfinite(array.data[i])) continue;
    std::string index;
    std::size_t rest = i;
    for (std::size_t d = array.shape.size(); d-- > 0;) {
      index = std::to_string(rest % array.shape[d]) + (index.empty() ? "" : ", ") + index;
      rest /= array.shape[d];
    }
    throw MakeError(name, ": element [", index, "] is ", array.data[i],
                    ": expected finite numbers");
  }
}

}  // namespace codiff::pipeline
