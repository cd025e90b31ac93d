#include "nslslam/io/ply.h"

#include <algorithm>
#include <charconv>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <string_view>
#include <system_error>

#include "nslslam/core/error.h"
#include "nslslam/io/atomic_file.h"

namespace nsl::io {
namespace {

constexpr size_t kReadBufferSize = size_t{1} << 20;
constexpr size_t kMaxHeaderBytes = size_t{1} << 20;
constexpr size_t kMaxAsciiLineBytes = size_t{16} << 20;
constexpr size_t kWriteFlushBytes = size_t{1} << 20;

bool HostIsLittleEndian() {
  const uint16_t one = 1;
  unsigned char first = 0;
  std::memcpy(&first, &one, 1);
  return first == 1;
}

// ---------------------------------------------------------------------------------------------
// Buffered, bounds-checked file reading.

enum class LineStatus { kEof, kOk, kTooLong };

class FileReader {
 public:
  explicit FileReader(const std::string& path) : path_(path) {
    std::error_code ec;
    const bool exists = std::filesystem::exists(path, ec);
    Require(exists && !ec, path, ": cannot open file (does not exist)");
    Require(std::filesystem::is_regular_file(path, ec) && !ec, path,
            ": cannot open file (not a regular file)");
    in_.open(path, std::ios::binary);
    Require(in_.is_open(), path, ": cannot open file");
    in_.seekg(0, std::ios::end);
    const std::streamoff end = in_.tellg();
    Require(end >= 0, path, ": cannot determine the file size");
    size_ = static_cast<uint64_t>(end);
    in_.seekg(0, std::ios::beg);
    Require(in_.good(), path, ": cannot read file");
    buf_.resize(
        static_cast<size_t>(std::min<uint64_t>(std::max<uint64_t>(size_, 1), kReadBufferSize)));
  }

  uint64_t size() const { return size_; }
  uint64_t pos() const { return base_ + cur_; }
  uint64_t remaining() const { return size_ > pos() ? size_ - pos() : 0; }

  // Reads exactly n bytes; returns false if the file ends first.
  bool Read(void* dst, size_t n) {
    auto* out = static_cast<char*>(dst);
    while (n > 0) {
      if (cur_ == end_ && !Fill()) return false;
      const size_t k = std::min(n, end_ - cur_);
      std::memcpy(out, buf_.data() + cur_, k);
      out += k;
      cur_ += k;
      n -= k;
    }
    return true;
  }

  // Skips n bytes; returns false (and skips nothing) if fewer remain.
  bool Skip(uint64_t n) {
    if (n > remaining()) return false;
    if (n <= end_ - cur_) {
      cur_ += static_cast<size_t>(n);
      return true;
    }
    const uint64_t target = pos() + n;
    in_.clear();
    in_.seekg(static_cast<std::streamoff>(target), std::ios::beg);
    Require(!in_.fail(), path_, ": seek failed");
    base_ = target;
    cur_ = end_ = 0;
    return true;
  }

  // Reads one line without its '\n' (and without a trailing '\r'). kEof when nothing is left;
  // kTooLong when the line exceeds max_len bytes (the reader is then left mid-line).
  LineStatus ReadLine(std::string* line, size_t max_len) {
    line->clear();
    bool any = false;
    for (;;) {
      if (cur_ == end_ && !Fill()) {
        if (!any) return LineStatus::kEof;
        break;
      }
      any = true;
      const char* start = buf_.data() + cur_;
      const size_t avail = end_ - cur_;
      const void* nl = std::memchr(start, '\n', avail);
      const size_t k =
          nl != nullptr ? static_cast<size_t>(static_cast<const char*>(nl) - start) : avail;
      if (line->size() + k > max_len) return LineStatus::kTooLong;
      line->append(start, k);
      cur_ += k;
      if (nl != nullptr) {
        ++cur_;
        break;
      }
    }
    if (!line->empty() && line->back() == '\r') line->pop_back();
    return LineStatus::kOk;
  }

 private:
  bool Fill() {
    base_ += end_;
    cur_ = end_ = 0;
    if (base_ >= size_) return false;
    in_.read(buf_.data(), static_cast<std::streamsize>(buf_.size()));
    const std::streamsize got = in_.gcount();
    if (got <= 0) return false;
    end_ = static_cast<size_t>(got);
    return true;
  }

  std::string path_;
  std::ifstream in_;
  std::vector<char> buf_;
  uint64_t size_ = 0;
  uint64_t base_ = 0;  // file offset of buf_[0]
  size_t cur_ = 0;
  size_t end_ = 0;
};

void Tokenize(std::string_view line, std::vector<std::string_view>* out) {
  std::vector<std::string_view>& tokens = *out;
  tokens.clear();
  size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && (line[i] == ' ' || line[i] == '\t' || line[i] == '\r')) ++i;
    const size_t start = i;
    while (i < line.size() && line[i] != ' ' && line[i] != '\t' && line[i] != '\r') ++i;
    if (i > start) tokens.push_back(line.substr(start, i - start));
  }
}

std::vector<std::string_view> Tokenize(std::string_view line) {
  std::vector<std::string_view> tokens;
  Tokenize(line, &tokens);
  return tokens;
}

// ---------------------------------------------------------------------------------------------
// Types and values.

bool ParseTypeName(std::string_view s, PlyType* type) {
  struct Entry {
    const char* name;
    PlyType type;
  };
  static const Entry kTypes[] = {
      {"char", PlyType::kInt8},      {"int8", PlyType::kInt8},       {"uchar", PlyType::kUInt8},
      {"uint8", PlyType::kUInt8},    {"short", PlyType::kInt16},     {"int16", PlyType::kInt16},
      {"ushort", PlyType::kUInt16},  {"uint16", PlyType::kUInt16},   {"int", PlyType::kInt32},
      {"int32", PlyType::kInt32},    {"uint", PlyType::kUInt32},     {"uint32", PlyType::kUInt32},
      {"float", PlyType::kFloat32},  {"float32", PlyType::kFloat32}, {"double", PlyType::kFloat64},
      {"float64", PlyType::kFloat64}};
  for (const auto& e : kTypes) {
    if (s == e.name) {
      *type = e.type;
      return true;
    }
  }
  return false;
}

bool IsIntegerType(PlyType t) { return t != PlyType::kFloat32 && t != PlyType::kFloat64; }

void TypeRange(PlyType t, double* lo, double* hi) {
  switch (t) {
    case PlyType::kInt8:
      *lo = -128;
      *hi = 127;
      return;
    case PlyType::kUInt8:
      *lo = 0;
      *hi = 255;
      return;
    case PlyType::kInt16:
      *lo = -32768;
      *hi = 32767;
      return;
    case PlyType::kUInt16:
      *lo = 0;
      *hi = 65535;
      return;
    case PlyType::kInt32:
      *lo = -2147483648.0;
      *hi = 2147483647.0;
      return;
    case PlyType::kUInt32:
      *lo = 0;
      *hi = 4294967295.0;
      return;
    case PlyType::kFloat32:
    case PlyType::kFloat64:
      break;
  }
  *lo = -std::numeric_limits<double>::infinity();
  *hi = std::numeric_limits<double>::infinity();
}

// Decodes one binary value of type t at p (PlyTypeSize(t) readable bytes).
double Decode(PlyType t, const unsigned char* p, bool swap) {
  unsigned char b[8];
  const size_t n = PlyTypeSize(t);
  std::memcpy(b, p, n);
  if (swap) std::reverse(b, b + n);
  switch (t) {
    case PlyType::kInt8: {
      int8_t v;
      std::memcpy(&v, b, 1);
      return v;
    }
    case PlyType::kUInt8: {
      uint8_t v;
      std::memcpy(&v, b, 1);
      return v;
    }
    case PlyType::kInt16: {
      int16_t v;
      std::memcpy(&v, b, 2);
      return v;
    }
    case PlyType::kUInt16: {
      uint16_t v;
      std::memcpy(&v, b, 2);
      return v;
    }
    case PlyType::kInt32: {
      int32_t v;
      std::memcpy(&v, b, 4);
      return v;
    }
    case PlyType::kUInt32: {
      uint32_t v;
      std::memcpy(&v, b, 4);
      return v;
    }
    case PlyType::kFloat32: {
      float v;
      std::memcpy(&v, b, 4);
      return static_cast<double>(v);
    }
    case PlyType::kFloat64: {
      double v;
      std::memcpy(&v, b, 8);
      return v;
    }
  }
  return 0.0;
}

enum class ValueStatus { kOk, kNotANumber, kOutOfRange, kNotAnInteger };

// Parses one ASCII value of type t into *out. Values too small for a floating type read as 0 (or
// a subnormal), as strtod does; too large ones are out of range.
ValueStatus ParseAsciiValue(std::string_view tok, PlyType t, double* out) {
  std::string_view s = tok;
  if (s.size() > 1 && s[0] == '+' && s[1] != '-' && s[1] != '+') s.remove_prefix(1);
  const char* b = s.data();
  const char* e = s.data() + s.size();
  auto underflow = [&](double* v) {
    long double wide = 0.0L;
    const auto res = std::from_chars(b, e, wide);
    if (res.ec != std::errc() || res.ptr != e || !(std::fabs(wide) < 1.0L)) {
      return ValueStatus::kOutOfRange;
    }
    *v = t == PlyType::kFloat32 ? static_cast<double>(static_cast<float>(wide))
                                : static_cast<double>(wide);
    return ValueStatus::kOk;
  };
  if (t == PlyType::kFloat32) {
    float v = 0.0f;
    const auto res = std::from_chars(b, e, v);
    if (res.ec == std::errc::result_out_of_range && res.ptr == e) return underflow(out);
    if (res.ec != std::errc() || res.ptr != e) return ValueStatus::kNotANumber;
    *out = static_cast<double>(v);
    return ValueStatus::kOk;
  }
  if (t == PlyType::kFloat64) {
    const auto res = std::from_chars(b, e, *out);
    if (res.ec == std::errc::result_out_of_range && res.ptr == e) return underflow(out);
    if (res.ec != std::errc() || res.ptr != e) return ValueStatus::kNotANumber;
    return ValueStatus::kOk;
  }
  double v = 0.0;
  long long iv = 0;
  const auto ires = std::from_chars(b, e, iv);
  if (ires.ec == std::errc() && ires.ptr == e) {
    v = static_cast<double>(iv);
  } else {
    const auto res = std::from_chars(b, e, v);
    if (res.ec == std::errc::result_out_of_range && res.ptr == e) return ValueStatus::kOutOfRange;
    if (res.ec != std::errc() || res.ptr != e) return ValueStatus::kNotANumber;
    if (!std::isfinite(v)) return ValueStatus::kOutOfRange;
    if (std::floor(v) != v) return ValueStatus::kNotAnInteger;
  }
  double lo = 0, hi = 0;
  TypeRange(t, &lo, &hi);
  if (v < lo || v > hi) return ValueStatus::kOutOfRange;
  *out = v;
  return ValueStatus::kOk;
}

[[noreturn]] void FailValue(ValueStatus st, const std::string& where, const std::string& what,
                            std::string_view tok, PlyType t) {
  switch (st) {
    case ValueStatus::kNotAnInteger:
      Fail(where, ": ", what, " of integer type ", PlyTypeName(t), " is not an integer: '", tok,
           "'");
    case ValueStatus::kOutOfRange:
      Fail(where, ": ", what, " is out of range for ", PlyTypeName(t), ": '", tok, "'");
    case ValueStatus::kNotANumber:
    case ValueStatus::kOk:
      break;
  }
  Fail(where, ": ", what, " is not a number: '", tok, "'");
}

// ---------------------------------------------------------------------------------------------
// Header.

bool ParseCount(std::string_view s, uint64_t* out) {
  if (s.empty() || s.size() > 19) return false;
  uint64_t v = 0;
  for (char c : s) {
    if (c < '0' || c > '9') return false;
    v = v * 10 + static_cast<uint64_t>(c - '0');
  }
  *out = v;
  return true;
}

std::string RestOfLine(const std::string& line, const std::string& keyword) {
  size_t p = line.find(keyword);
  if (p == std::string::npos) return "";
  p += keyword.size();
  if (p < line.size() && (line[p] == ' ' || line[p] == '\t')) ++p;
  return line.substr(p);
}

uint64_t MinRowBytes(const PlyElement& e) {
  uint64_t n = 0;
  for (const auto& p : e.properties) n += PlyTypeSize(p.is_list ? p.count_type : p.type);
  return n;
}

bool IsFixedSize(const PlyElement& e) {
  return std::none_of(e.properties.begin(), e.properties.end(),
                      [](const PlyProperty& p) { return p.is_list; });
}

[[noreturn]] void FailTruncated(const std::string& path, const PlyElement& e, uint64_t read) {
  Fail(path, ": truncated data: expected ", e.count, " ", e.name, " elements, file ends after ",
       read);
}

// Rejects element counts that cannot possibly fit in the rest of the file, before any reader
// allocates memory for them.
void CheckCountsAgainstSize(const PlyHeader& h, uint64_t body_bytes, const std::string& path) {
  uint64_t budget = body_bytes;
  bool exact = true;  // every element so far had a fixed size, so `budget` is exact
  for (const auto& e : h.elements) {
    if (e.count == 0 || e.properties.empty()) continue;
    if (h.format == PlyFormat::kAscii) {
      // Every value needs at least one character plus one separator (the last one maybe not).
      const uint64_t per_row = 2 * static_cast<uint64_t>(e.properties.size());
      if (e.count > (budget + 1) / per_row) {
        Fail(path, ": expected ", e.count, " ", e.name,
             " elements, but the file is too short to hold them (", body_bytes, " bytes of data)");
      }
      budget -= std::min(budget, e.count * per_row);
      continue;
    }
    const uint64_t min_row = MinRowBytes(e);
    if (e.count > budget / min_row) {
      if (exact && IsFixedSize(e)) FailTruncated(path, e, budget / min_row);
      Fail(path, ": expected ", e.count, " ", e.name,
           " elements, but the file is too short to hold them (at least ", min_row, " bytes each, ",
           budget, " bytes left)");
    }
    budget -= e.count * min_row;
    if (!IsFixedSize(e)) exact = false;
  }
}

PlyHeader ParseHeader(FileReader& r, const std::string& path) {
  PlyHeader h;
  std::string line;
  LineStatus st = r.ReadLine(&line, 16);
  while (!line.empty() && (line.back() == ' ' || line.back() == '\t')) line.pop_back();
  if (st != LineStatus::kOk || line != "ply") {
    Fail(path, ": not a PLY file (the first line must be 'ply')");
  }
  int line_no = 1;
  bool have_format = false;
  for (;;) {
    if (r.pos() > kMaxHeaderBytes) Fail(path, ": no end_header within the first 1 MiB");
    st = r.ReadLine(&line, kMaxHeaderBytes);
    if (st == LineStatus::kEof) Fail(path, ": header has no end_header line");
    if (st == LineStatus::kTooLong) Fail(path, ": no end_header within the first 1 MiB");
    ++line_no;
    const std::string where = Str(path, ":", line_no);
    const auto tok = Tokenize(line);
    if (tok.empty()) continue;
    const std::string_view kw = tok[0];
    if (kw == "comment") {
      h.comments.push_back(RestOfLine(line, "comment"));
    } else if (kw == "obj_info") {
      h.obj_info.push_back(RestOfLine(line, "obj_info"));
    } else if (kw == "format") {
      Require(!have_format, where, ": repeated format line");
      Require(h.elements.empty(), where, ": format line must come before the elements");
      if (tok.size() != 3) Fail(where, ": bad format line '", line, "'");
      if (tok[1] == "ascii") {
        h.format = PlyFormat::kAscii;
      } else if (tok[1] == "binary_little_endian") {
        h.format = PlyFormat::kBinaryLittleEndian;
      } else if (tok[1] == "binary_big_endian") {
        h.format = PlyFormat::kBinaryBigEndian;
      } else {
        Fail(where, ": bad format line '", line,
             "' (expected ascii, binary_little_endian or binary_big_endian)");
      }
      if (tok[2] != "1.0" && tok[2] != "1") {
        Fail(where, ": bad format line '", line, "' (unsupported version, expected 1.0)");
      }
      have_format = true;
    } else if (kw == "element") {
      if (tok.size() != 3) Fail(where, ": bad element line '", line, "'");
      PlyElement e;
      e.name = std::string(tok[1]);
      if (!ParseCount(tok[2], &e.count) ||
          e.count > static_cast<uint64_t>(std::numeric_limits<int64_t>::max())) {
        Fail(where, ": bad element count '", tok[2], "' for element '", e.name, "'");
      }
      Require(h.Find(e.name) < 0, where, ": repeated element '", e.name, "'");
      h.elements.push_back(std::move(e));
    } else if (kw == "property") {
      Require(!h.elements.empty(), where, ": property before any element");
      PlyElement& e = h.elements.back();
      PlyProperty p;
      if (tok.size() >= 2 && tok[1] == "list") {
        if (tok.size() != 5) Fail(where, ": bad property list line '", line, "'");
        if (!ParseTypeName(tok[2], &p.count_type)) {
          Fail(where, ": unknown type '", tok[2], "'");
        }
        if (!ParseTypeName(tok[3], &p.type)) Fail(where, ": unknown type '", tok[3], "'");
        Require(IsIntegerType(p.count_type), where,
                ": list count type must be an integer type, got '", tok[2], "'");
        p.is_list = true;
        p.name = std::string(tok[4]);
      } else {
        if (tok.size() != 3) Fail(where, ": bad property line '", line, "'");
        if (!ParseTypeName(tok[1], &p.type)) Fail(where, ": unknown type '", tok[1], "'");
        p.name = std::string(tok[2]);
      }
      Require(e.Find(p.name) < 0, where, ": repeated property '", p.name, "' in element '", e.name,
              "'");
      e.properties.push_back(std::move(p));
    } else if (kw == "end_header") {
      Require(tok.size() == 1, where, ": bad end_header line '", line, "'");
      break;
    } else {
      Fail(where, ": unknown header keyword '", kw, "'");
    }
  }
  Require(have_format, path, ": header has no format line");
  h.data_offset = r.pos();
  h.header_lines = line_no;
  CheckCountsAgainstSize(h, r.size() - h.data_offset, path);
  return h;
}

// ---------------------------------------------------------------------------------------------
// Body: reads every element in file order and hands each row to a per-element handler.

struct Row {
  std::vector<double> scalars;             // by property index (list slots unused)
  std::vector<std::vector<double>> lists;  // by property index (scalar slots unused)
};
// Called once per row with the element-local row index.
using RowFn = std::function<void(uint64_t, const Row&)>;
// Returns the handler for element `index`, or an empty RowFn to skip that element.
using HandlerFor = std::function<RowFn(size_t index, const PlyElement&)>;

class BodyReader {
 public:
  BodyReader(FileReader& r, const PlyHeader& h, const std::string& path)
      : r_(r), h_(h), path_(path), line_no_(h.header_lines) {
    const bool file_little = h.format == PlyFormat::kBinaryLittleEndian;
    swap_ = file_little != HostIsLittleEndian();
  }

  void Run(const HandlerFor& handler_for) {
    for (size_t i = 0; i < h_.elements.size(); ++i) {
      const PlyElement& e = h_.elements[i];
      const RowFn fn = handler_for(i, e);
      if (e.properties.empty() || e.count == 0) continue;
      if (h_.format == PlyFormat::kAscii) {
        ReadAscii(e, fn);
      } else {
        ReadBinary(e, fn);
      }
    }
  }

 private:
  void PrepareRow(const PlyElement& e, Row* row) {
    row->scalars.assign(e.properties.size(), 0.0);
    row->lists.resize(e.properties.size());
  }

  void ReadBinary(const PlyElement& e, const RowFn& fn) {
    const bool fixed = IsFixedSize(e);
    const uint64_t row_bytes = MinRowBytes(e);
    if (!fn && fixed) {
      if (e.count > r_.remaining() / row_bytes) FailTruncated(path_, e, r_.remaining() / row_bytes);
      Require(r_.Skip(e.count * row_bytes), path_, ": seek failed");
      return;
    }
    Row row;
    PrepareRow(e, &row);
    std::vector<unsigned char> bytes;
    if (fixed) bytes.resize(static_cast<size_t>(row_bytes));
    unsigned char scalar[8];
    for (uint64_t i = 0; i < e.count; ++i) {
      if (fixed) {
        if (!r_.Read(bytes.data(), bytes.size())) FailTruncated(path_, e, i);
        size_t off = 0;
        for (size_t k = 0; k < e.properties.size(); ++k) {
          const PlyType t = e.properties[k].type;
          row.scalars[k] = Decode(t, bytes.data() + off, swap_);
          off += PlyTypeSize(t);
        }
      } else {
        for (size_t k = 0; k < e.properties.size(); ++k) {
          const PlyProperty& p = e.properties[k];
          if (!p.is_list) {
            if (!r_.Read(scalar, PlyTypeSize(p.type))) FailTruncated(path_, e, i);
            row.scalars[k] = Decode(p.type, scalar, swap_);
            continue;
          }
          if (!r_.Read(scalar, PlyTypeSize(p.count_type))) FailTruncated(path_, e, i);
          const double c = Decode(p.count_type, scalar, swap_);
          if (c < 0) {
            Fail(path_, ": ", e.name, " ", i, ": list '", p.name, "' has negative count ",
                 static_cast<int64_t>(c));
          }
          const uint64_t n = static_cast<uint64_t>(c);
          const size_t item = PlyTypeSize(p.type);
          if (n > r_.remaining() / item) {
            Fail(path_, ": ", e.name, " ", i, ": list '", p.name, "' count ", n,
                 " is absurd or the file is truncated: only ", r_.remaining(),
                 " bytes of data remain (expected ", e.count, " ", e.name,
                 " elements, file ends after ", i, ")");
          }
          bytes.resize(static_cast<size_t>(n) * item);
          if (!r_.Read(bytes.data(), bytes.size())) FailTruncated(path_, e, i);
          auto& list = row.lists[k];
          list.resize(static_cast<size_t>(n));
          for (size_t j = 0; j < list.size(); ++j) {
            list[j] = Decode(p.type, bytes.data() + j * item, swap_);
          }
        }
      }
      if (fn) fn(i, row);
    }
  }

  void ReadAscii(const PlyElement& e, const RowFn& fn) {
    Row row;
    PrepareRow(e, &row);
    std::string line;
    std::vector<std::string_view> tok;
    for (uint64_t i = 0; i < e.count; ++i) {
      for (;;) {
        const LineStatus st = r_.ReadLine(&line, kMaxAsciiLineBytes);
        if (st == LineStatus::kEof) FailTruncated(path_, e, i);
        ++line_no_;
        if (st == LineStatus::kTooLong) Fail(path_, ":", line_no_, ": line longer than 16 MiB");
        Tokenize(line, &tok);
        if (!tok.empty()) break;
      }
      auto where = [&]() { return Str(path_, ":", line_no_); };
      size_t t = 0;
      for (size_t k = 0; k < e.properties.size(); ++k) {
        const PlyProperty& p = e.properties[k];
        if (t >= tok.size()) {
          Fail(where(), ": too few values for ", e.name, " ", i, " (", e.properties.size(),
               " properties, line ends before '", p.name, "')");
        }
        if (!p.is_list) {
          const ValueStatus st = ParseAsciiValue(tok[t], p.type, &row.scalars[k]);
          if (st != ValueStatus::kOk) {
            FailValue(st, where(), Str("property '", p.name, "' of ", e.name, " ", i), tok[t],
                      p.type);
          }
          ++t;
          continue;
        }
        double c = 0.0;
        const ValueStatus cst = ParseAsciiValue(tok[t], p.count_type, &c);
        if (cst != ValueStatus::kOk) {
          FailValue(cst, where(), Str("count of list '", p.name, "' of ", e.name, " ", i), tok[t],
                    p.count_type);
        }
        ++t;
        if (c < 0) {
          Fail(where(), ": ", e.name, " ", i, ": list '", p.name, "' has negative count ",
               static_cast<int64_t>(c));
        }
        const uint64_t n = static_cast<uint64_t>(c);
        if (n > tok.size() - t) {
          Fail(where(), ": ", e.name, " ", i, ": list '", p.name, "' count ", n,
               " is absurd: the line has only ", tok.size() - t, " more values");
        }
        auto& list = row.lists[k];
        list.resize(static_cast<size_t>(n));
        for (size_t j = 0; j < list.size(); ++j, ++t) {
          const ValueStatus st = ParseAsciiValue(tok[t], p.type, &list[j]);
          if (st != ValueStatus::kOk) {
            FailValue(st, where(), Str("item ", j, " of list '", p.name, "' of ", e.name, " ", i),
                      tok[t], p.type);
          }
        }
      }
      if (t != tok.size()) {
        Fail(where(), ": ", tok.size() - t, " extra values for ", e.name, " ", i, " (expected ", t,
             ")");
      }
      if (fn) fn(i, row);
    }
  }

  FileReader& r_;
  const PlyHeader& h_;
  const std::string& path_;
  bool swap_ = false;
  int line_no_ = 0;
};

// ---------------------------------------------------------------------------------------------
// Shared helpers for the format-specific readers.

const PlyElement& RequireElement(const PlyHeader& h, const std::string& name,
                                 const std::string& path, size_t* index) {
  const int i = h.Find(name);
  Require(i >= 0, path, ": missing required element '", name, "'");
  *index = static_cast<size_t>(i);
  return h.elements[*index];
}

int FindScalar(const PlyElement& e, const std::string& name, const std::string& path) {
  const int i = e.Find(name);
  if (i >= 0) {
    Require(!e.properties[static_cast<size_t>(i)].is_list, path, ": property '", name,
            "' of element '", e.name, "' must be a scalar, not a list");
  }
  return i;
}

int RequireScalar(const PlyElement& e, const std::string& name, const std::string& path) {
  const int i = FindScalar(e, name, path);
  Require(i >= 0, path, ": missing required property '", name, "' in element '", e.name, "'");
  return i;
}

// Finds a group of scalar properties that must be all present or all absent. Returns false when
// all are absent.
bool FindGroup(const PlyElement& e, const std::vector<std::string>& names, const std::string& path,
               std::vector<int>* idx) {
  idx->clear();
  bool any = false;
  for (const auto& n : names) {
    idx->push_back(FindScalar(e, n, path));
    any = any || idx->back() >= 0;
  }
  if (!any) return false;
  for (size_t k = 0; k < names.size(); ++k) {
    Require((*idx)[k] >= 0, path, ": missing required property '", names[k], "' in element '",
            e.name, "' (the other ", names.size() - 1, " of its group are present)");
  }
  return true;
}

uint8_t ColorFromValue(double v, PlyType t) {
  double c = v;
  if (t == PlyType::kFloat32 || t == PlyType::kFloat64) {
    if (!std::isfinite(v)) return 0;
    c = std::round(std::clamp(v, 0.0, 1.0) * 255.0);
  } else if (t == PlyType::kUInt16) {
    c = std::round(v / 257.0);
  }
  return static_cast<uint8_t>(std::clamp(c, 0.0, 255.0));
}

// Vertex positions, normals and colours shared by ReadPointCloud and ReadTriangleMesh.
struct VertexLayout {
  int x = -1, y = -1, z = -1;
  bool has_normals = false;
  std::vector<int> n;
  bool has_colors = false;
  std::vector<int> c;
  PlyType color_type[3] = {PlyType::kUInt8, PlyType::kUInt8, PlyType::kUInt8};

  VertexLayout(const PlyElement& e, const std::string& path) {
    x = RequireScalar(e, "x", path);
    y = RequireScalar(e, "y", path);
    z = RequireScalar(e, "z", path);
    has_normals = FindGroup(e, {"nx", "ny", "nz"}, path, &n);
    has_colors = FindGroup(e, {"red", "green", "blue"}, path, &c);
    if (!has_colors)
      has_colors = FindGroup(e, {"diffuse_red", "diffuse_green", "diffuse_blue"}, path, &c);
    if (has_colors) {
      for (int k = 0; k < 3; ++k) color_type[k] = e.properties[static_cast<size_t>(c[k])].type;
    }
  }

  void Fill(uint64_t i, const Row& row, const std::string& path, Eigen::Vector3f* p,
            Eigen::Vector3f* normal, std::array<uint8_t, 3>* color) const {
    const auto& s = row.scalars;
    *p = Eigen::Vector3f(static_cast<float>(s[static_cast<size_t>(x)]),
                         static_cast<float>(s[static_cast<size_t>(y)]),
                         static_cast<float>(s[static_cast<size_t>(z)]));
    Require(p->allFinite(), path, ": vertex ", i, ": position is not finite");
    if (has_normals) {
      *normal = Eigen::Vector3f(static_cast<float>(s[static_cast<size_t>(n[0])]),
                                static_cast<float>(s[static_cast<size_t>(n[1])]),
                                static_cast<float>(s[static_cast<size_t>(n[2])]));
      Require(normal->allFinite(), path, ": vertex ", i, ": normal is not finite");
    }
    if (has_colors) {
      for (size_t k = 0; k < 3; ++k) {
        (*color)[k] = ColorFromValue(s[static_cast<size_t>(c[k])], color_type[k]);
      }
    }
  }
};

// ---------------------------------------------------------------------------------------------
// Writing.

class PlyWriter {
 public:
  PlyWriter(const std::string& path, bool binary) : binary_(binary), file_(path) {
    little_ = HostIsLittleEndian();
  }

  void Header(const std::string& text) { buf_ += text; }

  void F32(float v) {
    if (binary_) {
      uint32_t u = 0;
      std::memcpy(&u, &v, 4);
      U32Bits(u);
    } else {
      char tmp[32];
      const auto res = std::to_chars(tmp, tmp + sizeof(tmp), v);
      buf_.append(tmp, res.ptr);
    }
  }
  void I32(int32_t v) {
    if (binary_) {
      uint32_t u = 0;
      std::memcpy(&u, &v, 4);
      U32Bits(u);
    } else {
      Int(v);
    }
  }
  void U8(uint8_t v) {
    if (binary_) {
      buf_.push_back(static_cast<char>(v));
    } else {
      Int(v);
    }
  }
  // Separator between ASCII values (no-op in binary).
  void Sep() {
    if (!binary_) buf_.push_back(' ');
  }
  // End of one element (newline in ASCII).
  void EndRow() {
    if (!binary_) buf_.push_back('\n');
    if (buf_.size() >= kWriteFlushBytes) Flush();
  }
  void Finish() {
    Flush();
    file_.Commit();
  }

 private:
  void Int(int64_t v) {
    char tmp[24];
    const auto res = std::to_chars(tmp, tmp + sizeof(tmp), v);
    buf_.append(tmp, res.ptr);
  }
  void U32Bits(uint32_t u) {
    unsigned char b[4];
    std::memcpy(b, &u, 4);
    if (!little_) std::reverse(b, b + 4);
    buf_.append(reinterpret_cast<const char*>(b), 4);
  }
  void Flush() {
    file_.Write(buf_);
    buf_.clear();
  }

  bool binary_;
  bool little_ = true;
  AtomicFile file_;
  std::string buf_;
};

std::string FormatLine(bool binary) {
  return binary ? "format binary_little_endian 1.0\n" : "format ascii 1.0\n";
}

void ValidateVertices(const std::string& path, const std::vector<Eigen::Vector3f>& v,
                      const std::vector<Eigen::Vector3f>& normals,
                      const std::vector<std::array<uint8_t, 3>>& colors) {
  Require(normals.empty() || normals.size() == v.size(), path, ": cannot write: ", normals.size(),
          " normals for ", v.size(), " vertices");
  Require(colors.empty() || colors.size() == v.size(), path, ": cannot write: ", colors.size(),
          " colors for ", v.size(), " vertices");
  for (size_t i = 0; i < v.size(); ++i) {
    Require(v[i].allFinite(), path, ": cannot write: vertex ", i, ": position is not finite");
  }
  for (size_t i = 0; i < normals.size(); ++i) {
    Require(normals[i].allFinite(), path, ": cannot write: vertex ", i, ": normal is not finite");
  }
}

std::string VertexHeader(size_t n, bool normals, bool colors) {
  std::string h = Str("element vertex ", n, "\n");
  h += "property float x\nproperty float y\nproperty float z\n";
  if (normals) h += "property float nx\nproperty float ny\nproperty float nz\n";
  if (colors) h += "property uchar red\nproperty uchar green\nproperty uchar blue\n";
  return h;
}

void WriteVertices(PlyWriter& w, const std::vector<Eigen::Vector3f>& v,
                   const std::vector<Eigen::Vector3f>& normals,
                   const std::vector<std::array<uint8_t, 3>>& colors) {
  for (size_t i = 0; i < v.size(); ++i) {
    w.F32(v[i].x());
    w.Sep();
    w.F32(v[i].y());
    w.Sep();
    w.F32(v[i].z());
    if (!normals.empty()) {
      for (int k = 0; k < 3; ++k) {
        w.Sep();
        w.F32(normals[i][k]);
      }
    }
    if (!colors.empty()) {
      for (size_t k = 0; k < 3; ++k) {
        w.Sep();
        w.U8(colors[i][k]);
      }
    }
    w.EndRow();
  }
}

}  // namespace

// -----------------------------------------------------------------------------------------------
// Public: types.

size_t PlyTypeSize(PlyType type) {
  switch (type) {
    case PlyType::kInt8:
    case PlyType::kUInt8:
      return 1;
    case PlyType::kInt16:
    case PlyType::kUInt16:
      return 2;
    case PlyType::kInt32:
    case PlyType::kUInt32:
    case PlyType::kFloat32:
      return 4;
    case PlyType::kFloat64:
      return 8;
  }
  return 1;
}

const char* PlyTypeName(PlyType type) {
  switch (type) {
    case PlyType::kInt8:
      return "char";
    case PlyType::kUInt8:
      return "uchar";
    case PlyType::kInt16:
      return "short";
    case PlyType::kUInt16:
      return "ushort";
    case PlyType::kInt32:
      return "int";
    case PlyType::kUInt32:
      return "uint";
    case PlyType::kFloat32:
      return "float";
    case PlyType::kFloat64:
      return "double";
  }
  return "?";
}

int PlyElement::Find(const std::string& property_name) const {
  for (size_t i = 0; i < properties.size(); ++i) {
    if (properties[i].name == property_name) return static_cast<int>(i);
  }
  return -1;
}

int PlyHeader::Find(const std::string& element_name) const {
  for (size_t i = 0; i < elements.size(); ++i) {
    if (elements[i].name == element_name) return static_cast<int>(i);
  }
  return -1;
}

const PlyPropertyData* PlyElementData::Find(const std::string& property_name) const {
  for (const auto& p : properties) {
    if (p.name == property_name) return &p;
  }
  return nullptr;
}

const PlyElementData* PlyData::Find(const std::string& element_name) const {
  for (const auto& e : elements) {
    if (e.name == element_name) return &e;
  }
  return nullptr;
}

// -----------------------------------------------------------------------------------------------
// Public: general reading.

PlyHeader ReadPlyHeader(const std::string& path) {
  FileReader r(path);
  return ParseHeader(r, path);
}

PlyData ReadPly(const std::string& path) {
  FileReader r(path);
  PlyData data;
  data.header = ParseHeader(r, path);
  for (const auto& e : data.header.elements) {
    PlyElementData ed;
    ed.name = e.name;
    ed.count = e.count;
    for (const auto& p : e.properties) {
      PlyPropertyData pd;
      pd.name = p.name;
      pd.is_list = p.is_list;
      // Counts were checked against the file size, so these reservations are bounded.
      if (p.is_list) {
        pd.offsets.reserve(static_cast<size_t>(e.count) + 1);
        pd.offsets.push_back(0);
      } else {
        pd.values.reserve(static_cast<size_t>(e.count));
      }
      ed.properties.push_back(std::move(pd));
    }
    data.elements.push_back(std::move(ed));
  }
  BodyReader body(r, data.header, path);
  body.Run([&](size_t index, const PlyElement&) -> RowFn {
    PlyElementData* ed = &data.elements[index];
    return [ed](uint64_t, const Row& row) {
      for (size_t k = 0; k < ed->properties.size(); ++k) {
        PlyPropertyData& pd = ed->properties[k];
        if (pd.is_list) {
          pd.values.insert(pd.values.end(), row.lists[k].begin(), row.lists[k].end());
          pd.offsets.push_back(pd.values.size());
        } else {
          pd.values.push_back(row.scalars[k]);
        }
      }
    };
  });
  return data;
}

// -----------------------------------------------------------------------------------------------
// Public: point clouds and meshes.

PointCloud ReadPointCloud(const std::string& path) {
  FileReader r(path);
  const PlyHeader h = ParseHeader(r, path);
  size_t vi = 0;
  const PlyElement& ve = RequireElement(h, "vertex", path, &vi);
  const VertexLayout layout(ve, path);
  PointCloud cloud;
  const size_t n = static_cast<size_t>(ve.count);
  cloud.points.resize(n);
  if (layout.has_normals) cloud.normals.resize(n);
  if (layout.has_colors) cloud.colors.resize(n);
  Eigen::Vector3f normal_dummy;
  std::array<uint8_t, 3> color_dummy{};
  BodyReader body(r, h, path);
  body.Run([&](size_t index, const PlyElement&) -> RowFn {
    if (index != vi) return {};
    return [&](uint64_t i, const Row& row) {
      const size_t j = static_cast<size_t>(i);
      layout.Fill(i, row, path, &cloud.points[j],
                  layout.has_normals ? &cloud.normals[j] : &normal_dummy,
                  layout.has_colors ? &cloud.colors[j] : &color_dummy);
    };
  });
  return cloud;
}

TriangleMesh ReadTriangleMesh(const std::string& path) {
  FileReader r(path);
  const PlyHeader h = ParseHeader(r, path);
  size_t vi = 0, fi = 0;
  const PlyElement& ve = RequireElement(h, "vertex", path, &vi);
  const PlyElement& fe = RequireElement(h, "face", path, &fi);
  const VertexLayout layout(ve, path);
  int list = fe.Find("vertex_indices");
  if (list < 0) list = fe.Find("vertex_index");
  Require(list >= 0, path, ": missing required property 'vertex_indices' in element 'face'");
  Require(fe.properties[static_cast<size_t>(list)].is_list, path, ": property '",
          fe.properties[static_cast<size_t>(list)].name, "' of element 'face' must be a list");
  Require(ve.count <= static_cast<uint64_t>(std::numeric_limits<int32_t>::max()), path,
          ": mesh has ", ve.count, " vertices, more than int32 face indices can address");
  TriangleMesh mesh;
  const size_t n = static_cast<size_t>(ve.count);
  mesh.vertices.resize(n);
  if (layout.has_normals) mesh.normals.resize(n);
  if (layout.has_colors) mesh.colors.resize(n);
  mesh.faces.reserve(static_cast<size_t>(fe.count));
  Eigen::Vector3f normal_dummy;
  std::array<uint8_t, 3> color_dummy{};
  const double nverts = static_cast<double>(ve.count);
  const size_t list_index = static_cast<size_t>(list);
  BodyReader body(r, h, path);
  body.Run([&](size_t index, const PlyElement&) -> RowFn {
    if (index == vi) {
      return [&](uint64_t i, const Row& row) {
        const size_t j = static_cast<size_t>(i);
        layout.Fill(i, row, path, &mesh.vertices[j],
                    layout.has_normals ? &mesh.normals[j] : &normal_dummy,
                    layout.has_colors ? &mesh.colors[j] : &color_dummy);
      };
    }
    if (index == fi) {
      return [&](uint64_t i, const Row& row) {
        const auto& idx = row.lists[list_index];
        Require(idx.size() >= 3, path, ": face ", i, " has only ", idx.size(),
                " vertices (at least 3 needed)");
        for (double v : idx) {
          if (!(v >= 0 && v < nverts) || std::floor(v) != v) {
            Fail(path, ": face ", i, ": vertex index ", v, " out of range [0, ", ve.count, ")");
          }
        }
        const int32_t a = static_cast<int32_t>(idx[0]);
        for (size_t k = 1; k + 1 < idx.size(); ++k) {
          mesh.faces.push_back({a, static_cast<int32_t>(idx[k]), static_cast<int32_t>(idx[k + 1])});
        }
      };
    }
    return {};
  });
  return mesh;
}

void WritePointCloud(const std::string& path, const PointCloud& cloud, bool binary) {
  ValidateVertices(path, cloud.points, cloud.normals, cloud.colors);
  PlyWriter w(path, binary);
  w.Header("ply\n" + FormatLine(binary) + "comment written by nslslam\n" +
           VertexHeader(cloud.points.size(), !cloud.normals.empty(), !cloud.colors.empty()) +
           "end_header\n");
  WriteVertices(w, cloud.points, cloud.normals, cloud.colors);
  w.Finish();
}

void WriteTriangleMesh(const std::string& path, const TriangleMesh& mesh, bool binary) {
  ValidateVertices(path, mesh.vertices, mesh.normals, mesh.colors);
  const auto nv = static_cast<int64_t>(mesh.vertices.size());
  for (size_t i = 0; i < mesh.faces.size(); ++i) {
    for (int32_t v : mesh.faces[i]) {
      Require(v >= 0 && v < nv, path, ": cannot write: face ", i, ": vertex index ", v,
              " out of range [0, ", nv, ")");
    }
  }
  PlyWriter w(path, binary);
  w.Header("ply\n" + FormatLine(binary) + "comment written by nslslam\n" +
           VertexHeader(mesh.vertices.size(), !mesh.normals.empty(), !mesh.colors.empty()) +
           Str("element face ", mesh.faces.size(), "\n") +
           "property list uchar int vertex_indices\nend_header\n");
  WriteVertices(w, mesh.vertices, mesh.normals, mesh.colors);
  for (const auto& f : mesh.faces) {
    w.U8(3);
    for (int32_t v : f) {
      w.Sep();
      w.I32(v);
    }
    w.EndRow();
  }
  w.Finish();
}

// -----------------------------------------------------------------------------------------------
// Public: Gaussians.

GaussianCloud ReadGaussians(const std::string& path) {
  FileReader r(path);
  const PlyHeader h = ParseHeader(r, path);
  size_t vi = 0;
  const PlyElement& ve = RequireElement(h, "vertex", path, &vi);
  static const char* kRequired[] = {"x",      "y",       "z",       "f_dc_0",  "f_dc_1",
                                    "f_dc_2", "opacity", "scale_0", "scale_1", "scale_2",
                                    "rot_0",  "rot_1",   "rot_2",   "rot_3"};
  constexpr size_t kNumRequired = sizeof(kRequired) / sizeof(kRequired[0]);
  size_t req[kNumRequired];
  for (size_t k = 0; k < kNumRequired; ++k) {
    req[k] = static_cast<size_t>(RequireScalar(ve, kRequired[k], path));
  }
  std::vector<int> normal_idx;
  const bool has_normals = FindGroup(ve, {"nx", "ny", "nz"}, path, &normal_idx);

  // f_rest_j: indices must be exactly 0..M-1, M a multiple of 3.
  std::vector<int> rest_idx;
  for (size_t k = 0; k < ve.properties.size(); ++k) {
    const std::string& name = ve.properties[k].name;
    if (name.rfind("f_rest_", 0) != 0) continue;
    uint64_t j = 0;
    Require(ParseCount(std::string_view(name).substr(7), &j) && j < ve.properties.size(), path,
            ": bad property name '", name, "' in element 'vertex'");
    Require(!ve.properties[k].is_list, path, ": property '", name,
            "' of element 'vertex' must be a scalar, not a list");
    if (rest_idx.size() <= j) rest_idx.resize(static_cast<size_t>(j) + 1, -1);
    Require(rest_idx[static_cast<size_t>(j)] < 0, path, ": property f_rest_", j,
            " appears twice in element 'vertex' (as '", name, "')");
    rest_idx[static_cast<size_t>(j)] = static_cast<int>(k);
  }
  for (size_t j = 0; j < rest_idx.size(); ++j) {
    Require(rest_idx[j] >= 0, path, ": f_rest properties are not contiguous: f_rest_", j,
            " is missing but f_rest_", rest_idx.size() - 1, " is present");
  }
  Require(rest_idx.size() % 3 == 0, path, ": ", rest_idx.size(),
          " f_rest properties, not a multiple of 3");

  GaussianCloud g;
  const size_t n = static_cast<size_t>(ve.count);
  g.positions.resize(n);
  g.f_dc.resize(n);
  g.opacity_logits.resize(n);
  g.log_scales.resize(n);
  g.rotations.resize(n);
  if (has_normals) g.normals.resize(n);
  g.sh_rest_per_channel = static_cast<int>(rest_idx.size() / 3);
  g.f_rest.resize(n * rest_idx.size());
  const size_t nrest = rest_idx.size();

  BodyReader body(r, h, path);
  body.Run([&](size_t index, const PlyElement&) -> RowFn {
    if (index != vi) return {};
    return [&](uint64_t i, const Row& row) {
      const auto& s = row.scalars;
      const size_t j = static_cast<size_t>(i);
      auto get = [&](size_t prop) {
        const float v = static_cast<float>(s[prop]);
        if (!std::isfinite(v)) {
          Fail(path, ": vertex ", i, ": property '", ve.properties[prop].name, "' is not finite");
        }
        return v;
      };
      Eigen::Vector3f p(static_cast<float>(s[req[0]]), static_cast<float>(s[req[1]]),
                        static_cast<float>(s[req[2]]));
      Require(p.allFinite(), path, ": vertex ", i, ": position is not finite");
      g.positions[j] = p;
      g.f_dc[j] = Eigen::Vector3f(get(req[3]), get(req[4]), get(req[5]));
      g.opacity_logits[j] = get(req[6]);
      g.log_scales[j] = Eigen::Vector3f(get(req[7]), get(req[8]), get(req[9]));
      g.rotations[j] = Eigen::Vector4f(get(req[10]), get(req[11]), get(req[12]), get(req[13]));
      if (has_normals) {
        g.normals[j] = Eigen::Vector3f(get(static_cast<size_t>(normal_idx[0])),
                                       get(static_cast<size_t>(normal_idx[1])),
                                       get(static_cast<size_t>(normal_idx[2])));
      }
      float* rest = g.f_rest.data() + j * nrest;
      for (size_t k = 0; k < nrest; ++k) rest[k] = get(static_cast<size_t>(rest_idx[k]));
    };
  });
  if (has_normals && std::all_of(g.normals.begin(), g.normals.end(),
                                 [](const Eigen::Vector3f& v) { return v.isZero(0.0f); })) {
    g.normals.clear();
  }
  return g;
}

void WriteGaussians(const std::string& path, const GaussianCloud& g) {
  const size_t n = g.size();
  auto check_size = [&](size_t got, const char* what) {
    Require(got == n, path, ": cannot write: ", got, " ", what, " for ", n, " Gaussians");
  };
  check_size(g.f_dc.size(), "f_dc");
  check_size(g.opacity_logits.size(), "opacity_logits");
  check_size(g.log_scales.size(), "log_scales");
  check_size(g.rotations.size(), "rotations");
  Require(g.normals.empty() || g.normals.size() == n, path, ": cannot write: ", g.normals.size(),
          " normals for ", n, " Gaussians");
  Require(g.sh_rest_per_channel >= 0, path, ": cannot write: negative sh_rest_per_channel ",
          g.sh_rest_per_channel);
  const size_t nrest = 3 * static_cast<size_t>(g.sh_rest_per_channel);
  Require(g.f_rest.size() == n * nrest, path, ": cannot write: f_rest has ", g.f_rest.size(),
          " values, expected ", n, " x ", nrest);
  for (size_t i = 0; i < n; ++i) {
    Require(g.positions[i].allFinite(), path, ": cannot write: Gaussian ", i,
            ": position is not finite");
    const bool finite = g.f_dc[i].allFinite() && std::isfinite(g.opacity_logits[i]) &&
                        g.log_scales[i].allFinite() && g.rotations[i].allFinite() &&
                        (g.normals.empty() || g.normals[i].allFinite()) &&
                        std::all_of(g.f_rest.begin() + static_cast<std::ptrdiff_t>(i * nrest),
                                    g.f_rest.begin() + static_cast<std::ptrdiff_t>((i + 1) * nrest),
                                    [](float v) { return std::isfinite(v); });
    Require(finite, path, ": cannot write: Gaussian ", i, " has a non-finite value");
  }

  std::string header = Str("ply\nformat binary_little_endian 1.0\nelement vertex ", n, "\n");
  for (const char* name : {"x", "y", "z", "nx", "ny", "nz", "f_dc_0", "f_dc_1", "f_dc_2"}) {
    header += Str("property float ", name, "\n");
  }
  for (size_t k = 0; k < nrest; ++k) header += Str("property float f_rest_", k, "\n");
  for (const char* name :
       {"opacity", "scale_0", "scale_1", "scale_2", "rot_0", "rot_1", "rot_2", "rot_3"}) {
    header += Str("property float ", name, "\n");
  }
  header += "end_header\n";

  PlyWriter w(path, true);
  w.Header(header);
  for (size_t i = 0; i < n; ++i) {
    for (int k = 0; k < 3; ++k) w.F32(g.positions[i][k]);
    for (int k = 0; k < 3; ++k) w.F32(g.normals.empty() ? 0.0f : g.normals[i][k]);
    for (int k = 0; k < 3; ++k) w.F32(g.f_dc[i][k]);
    for (size_t k = 0; k < nrest; ++k) w.F32(g.f_rest[i * nrest + k]);
    w.F32(g.opacity_logits[i]);
    for (int k = 0; k < 3; ++k) w.F32(g.log_scales[i][k]);
    for (int k = 0; k < 4; ++k) w.F32(g.rotations[i][k]);
    w.EndRow();
  }
  w.Finish();
}

}  // namespace nsl::io
