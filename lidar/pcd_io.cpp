#include "lidar/pcd_io.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <sstream>
#include <vector>

#include "sim/base/error.h"
#include "sim/base/files.h"

namespace codiff::lidar {

namespace {

struct Field {
  std::string name;
  int size = 4;
  char type = 'F';
  int count = 1;
  int offset = 0;  // bytes into a binary record
};

std::vector<Field> FieldsFor(const PcdWriteOptions& o) {
  std::vector<Field> fields{{"x"}, {"y"}, {"z"}, {"intensity"}};
  if (o.ring) fields.push_back({"ring", 2, 'U'});
  if (o.time) fields.push_back({"time"});
  if (o.label) fields.push_back({"label", 4, 'I'});
  int offset = 0;
  for (Field& f : fields) {
    f.offset = offset;
    offset += f.size * f.count;
  }
  return fields;
}

// A field's value as the integer type it is stored in (ring, label, a packed rgb): NaN or a value
// T cannot hold is a broken file, not a cast with an undefined result.
template <typename T>
T FieldInteger(double value, const char* field, std::size_t point, const std::string& name) {
  if (!(value >= static_cast<double>(std::numeric_limits<T>::min()) &&
        value <= static_cast<double>(std::numeric_limits<T>::max()))) {
    throw MakeError(name, ": PCD point ", point, ": '", field, "' is ", value,
                    ", outside the range of its integer type");
  }
  return static_cast<T>(value);
}

template <typename T>
void Put(std::string* out, T value) {
  char bytes[sizeof(T)];
  std::memcpy(bytes, &value, sizeof(T));
  out->append(bytes, sizeof(T));
}

}  // namespace

std::string EncodePcd(const PointCloud& cloud, const PcdWriteOptions& options) {
  const std::vector<Field> fields = FieldsFor(options);
  std::ostringstream header;
  header << "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS";
  for (const Field& f : fields) header << ' ' << f.name;
  header << "\nSIZE";
  for (const Field& f : fields) header << ' ' << f.size;
  header << "\nTYPE";
  for (const Field& f : fields) header << ' ' << f.type;
  header << "\nCOUNT";
  for (std::size_t i = 0; i < fields.size(); ++i) header << " 1";
  header << "\nWIDTH " << cloud.size() << "\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS "
         << cloud.size() << "\nDATA "
         << (options.encoding == PcdEncoding::kAscii ? "ascii" : "binary") << "\n";
  std::string out = header.str();
  const std::size_t n = cloud.size();
  if (options.encoding == PcdEncoding::kBinary) {
    out.reserve(out.size() + n * 22);
    for (std::size_t i = 0; i < n; ++i) {
      Put(&out, cloud.x[i]);
      Put(&out, cloud.y[i]);
      Put(&out, cloud.z[i]);
      Put(&out, cloud.intensity[i]);
      if (options.ring) Put(&out, cloud.ring[i]);
      if (options.time) Put(&out, cloud.time[i]);
      if (options.label) Put(&out, cloud.label[i]);
    }
    return out;
  }
  char line[160];
  for (std::size_t i = 0; i < n; ++i) {
    // %.9g: every float reads back exactly.
    int len = std::snprintf(line, sizeof(line), "%.9g %.9g %.9g %.9g", cloud.x[i], cloud.y[i],
                            cloud.z[i], cloud.intensity[i]);
    if (options.ring) len += std::snprintf(line + len, sizeof(line) - len, " %u", cloud.ring[i]);
    if (options.time) len += std::snprintf(line + len, sizeof(line) - len, " %.9g", cloud.time[i]);
    if (options.label) len += std::snprintf(line + len, sizeof(line) - len, " %d", cloud.label[i]);
    out.append(line, len);
    out.push_back('\n');
  }
  return out;
}

void WritePcd(const std::string& path, const PointCloud& cloud, const PcdWriteOptions& options) {
  WriteFileAtomically(path, EncodePcd(cloud, options));
}

PointCloud ReadPcd(const std::string& path) { return DecodePcd(ReadFileOrThrow(path), path); }

PointCloud DecodePcd(const std::string& bytes, const std::string& name) {
  std::vector<Field> fields;
  std::vector<int> sizes, counts;
  std::vector<char> types;
  long width = -1, height = -1, points = -1;
  std::string data;
  std::size_t pos = 0;
  int line_number = 0;
  auto fail = [&](const std::string& why) -> Error {
    return MakeError(name, ":", line_number, ": PCD header: ", why);
  };
  while (data.empty()) {
    if (pos >= bytes.size()) throw fail("ends before its DATA line");
    const std::size_t eol = bytes.find('\n', pos);
    const std::string line =
        bytes.substr(pos, eol == std::string::npos ? std::string::npos : eol - pos);
    pos = eol == std::string::npos ? bytes.size() : eol + 1;
    ++line_number;
    if (line.empty() || line[0] == '#') continue;
    std::istringstream in(line);
    std::string key;
    in >> key;
    if (key == "FIELDS") {
      std::string f;
      while (in >> f) fields.push_back({f});
    } else if (key == "SIZE" || key == "COUNT") {
      int v = 0;
      auto& target = key == "SIZE" ? sizes : counts;
      while (in >> v) target.push_back(v);
    } else if (key == "TYPE") {
      char t = 0;
      while (in >> t) types.push_back(t);
    } else if (key == "WIDTH") {
      in >> width;
    } else if (key == "HEIGHT") {
      in >> height;
    } else if (key == "POINTS") {
      in >> points;
    } else if (key == "DATA") {
      in >> data;
    } else if (key != "VERSION" && key != "VIEWPOINT") {
      throw fail("unknown line '" + key + "'");
    }
  }
  if (fields.empty()) throw fail("no FIELDS");
  if (sizes.size() != fields.size() || types.size() != fields.size()) {
    throw fail("FIELDS, SIZE and TYPE have different lengths");
  }
  if (counts.empty()) counts.assign(fields.size(), 1);
  if (counts.size() != fields.size()) throw fail("COUNT and FIELDS have different lengths");
  for (const int c : counts) {
    if (c != 1) throw fail("fields with COUNT > 1 are not supported");
  }
  if (width < 0 || height < 0 || points < 0) throw fail("WIDTH, HEIGHT and POINTS are required");
  if (width != 0 && height > points / width) throw fail("WIDTH x HEIGHT differs from POINTS");
  if (width * height != points) throw fail("WIDTH x HEIGHT differs from POINTS");
  int record = 0;
  for (std::size_t i = 0; i < fields.size(); ++i) {
    const bool known = types[i] == 'F' ? (sizes[i] == 4 || sizes[i] == 8)
                                       : (types[i] == 'U' || types[i] == 'I') &&
                                             (sizes[i] == 1 || sizes[i] == 2 || sizes[i] == 4);
    if (!known) {
      throw fail("field '" + fields[i].name + "': TYPE " + std::string(1, types[i]) + " SIZE " +
                 std::to_string(sizes[i]) + " is not supported (F 4|8, U or I 1|2|4)");
    }
    fields[i].size = sizes[i];
    fields[i].type = types[i];
    fields[i].count = counts[i];
    fields[i].offset = record;
    record += sizes[i] * counts[i];
  }
  auto find = [&](const char* field) -> const Field* {
    for (const Field& f : fields) {
      if (f.name == field) return &f;
    }
    return nullptr;
  };
  const Field* fx = find("x");
  const Field* fy = find("y");
  const Field* fz = find("z");
  if (fx == nullptr || fy == nullptr || fz == nullptr) throw fail("needs fields x, y and z");
  for (const Field* f : {fx, fy, fz, find("intensity"), find("time")}) {
    if (f != nullptr && (f->type != 'F' || f->size != 4)) {
      throw fail("field '" + f->name + "' must be F 4");
    }
  }

  // Memory is set aside only for the rows the body can hold (an ASCII row takes at least two bytes
  // per field, "0 0 0\n"; a binary one `record` bytes): a header promising 10^12 points is an
  // error below, not an allocation failure here.
  const std::size_t n = static_cast<std::size_t>(points);
  const std::size_t min_row =
      data == "binary" ? static_cast<std::size_t>(record) : 2 * fields.size();
  PointCloud cloud;
  cloud.Reserve(std::min(n, (bytes.size() - pos) / min_row));
  // Reads one field of one record as a double (binary) from `base`.
  auto value = [](const char* base, const Field& f) -> double {
    const char* p = base + f.offset;
    switch (f.type) {
      case 'F': {
        if (f.size == 8) {
          double d = 0;
          std::memcpy(&d, p, 8);
          return d;
        }
        float v = 0;
        std::memcpy(&v, p, 4);
        return v;
      }
      case 'U': {
        if (f.size == 1) return static_cast<unsigned char>(*p);
        if (f.size == 2) {
          std::uint16_t v = 0;
          std::memcpy(&v, p, 2);
          return v;
        }
        std::uint32_t v = 0;
        std::memcpy(&v, p, 4);
        return v;
      }
      default: {
        if (f.size == 1) return static_cast<signed char>(*p);
        if (f.size == 2) {
          std::int16_t v = 0;
          std::memcpy(&v, p, 2);
          return v;
        }
        std::int32_t v = 0;
        std::memcpy(&v, p, 4);
        return v;
      }
    }
  };
  const Field* fi = find("intensity");
  // OPV2V (written by Open3D) keeps intensity in the red byte of a packed "rgb" field.
  const Field* frgb = fi == nullptr ? find("rgb") : nullptr;
  if (frgb != nullptr && frgb->size != 4) throw fail("field 'rgb' must have SIZE 4");
  auto red = [](std::uint32_t packed) {
    return static_cast<float>((packed >> 16) & 0xffu) / 255.0f;
  };
  const Field* fr = find("ring");
  const Field* ft = find("time");
  const Field* fl = find("label");
  if (data == "binary") {
    if (bytes.size() - pos != n * static_cast<std::size_t>(record)) {
      throw MakeError(name, ": PCD body has ", bytes.size() - pos,
                      " bytes but the header promises ", n, " points of ", record, " bytes");
    }
    for (std::size_t i = 0; i < n; ++i) {
      const char* base = bytes.data() + pos + i * record;
      float intensity = fi ? static_cast<float>(value(base, *fi)) : 0.0f;
      if (frgb != nullptr) {
        std::uint32_t packed = 0;
        std::memcpy(&packed, base + frgb->offset, 4);  // the bits, whatever TYPE says
        intensity = red(packed);
      }
      cloud.Add(static_cast<float>(value(base, *fx)), static_cast<float>(value(base, *fy)),
                static_cast<float>(value(base, *fz)), intensity,
                fr ? FieldInteger<std::uint16_t>(value(base, *fr), "ring", i + 1, name) : 0,
                ft ? static_cast<float>(value(base, *ft)) : 0.0f,
                fl ? FieldInteger<std::int32_t>(value(base, *fl), "label", i + 1, name) : 0);
    }
  } else if (data == "ascii") {
    std::vector<double> row(fields.size());
    std::size_t read = 0;
    const char* p = bytes.data() + pos;
    const char* end = bytes.data() + bytes.size();
    while (p < end) {
      while (p < end && (*p == ' ' || *p == '\r')) ++p;
      if (p < end && *p == '\n') {
        ++p;
        continue;
      }
      if (p >= end) break;
      if (read == n) throw MakeError(name, ": PCD body has more rows than POINTS ", n);
      for (std::size_t k = 0; k < fields.size(); ++k) {
        char* next = nullptr;
        row[k] = std::strtod(p, &next);
        if (next == p) {
          throw MakeError(name, ": PCD row ", read + 1, ": expected ", fields.size(), " numbers");
        }
        p = next;
      }
      while (p < end && (*p == ' ' || *p == '\r')) ++p;
      if (p < end && *p != '\n') {
        throw MakeError(name, ": PCD row ", read + 1, ": more values than the ", fields.size(),
                        " fields");
      }
      auto at = [&](const Field* f) { return row[f - fields.data()]; };
      float intensity = fi ? static_cast<float>(at(fi)) : 0.0f;
      if (frgb != nullptr) {
        std::uint32_t packed = 0;
        if (frgb->type == 'F') {
          const float bits = static_cast<float>(at(frgb));
          std::memcpy(&packed, &bits, 4);
        } else {
          packed = frgb->type == 'U' ? FieldInteger<std::uint32_t>(at(frgb), "rgb", read + 1, name)
                                     : static_cast<std::uint32_t>(FieldInteger<std::int32_t>(
                                           at(frgb), "rgb", read + 1, name));
        }
        intensity = red(packed);
      }
      cloud.Add(static_cast<float>(at(fx)), static_cast<float>(at(fy)), static_cast<float>(at(fz)),
                intensity, fr ? FieldInteger<std::uint16_t>(at(fr), "ring", read + 1, name) : 0,
                ft ? static_cast<float>(at(ft)) : 0.0f,
                fl ? FieldInteger<std::int32_t>(at(fl), "label", read + 1, name) : 0);
      ++read;
    }
    if (read != n) throw MakeError(name, ": PCD body has ", read, " rows but POINTS is ", n);
  } else {
    throw fail("DATA '" + data + "' is not supported (ascii or binary)");
  }
  // LiDAR returns are dense: a NaN or infinite coordinate is a broken file, not a point.
  for (std::size_t i = 0; i < cloud.size(); ++i) {
    if (!std::isfinite(cloud.x[i]) || !std::isfinite(cloud.y[i]) || !std::isfinite(cloud.z[i])) {
      throw MakeError(name, ": PCD point ", i + 1, " has a non-finite coordinate (", cloud.x[i],
                      ", ", cloud.y[i], ", ", cloud.z[i],
                      "); expected a dense cloud of finite x y z");
    }
  }
  return cloud;
}

}  // namespace codiff::lidar
