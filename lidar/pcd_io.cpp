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

namespace {

// The header's lines as they stand in the file, before they are checked.
struct PcdHeader {
  std::vector<Field> fields;
  std::vector<int> sizes, counts;
  std::vector<char> types;
  long width = -1, height = -1, points = -1;
  std::string data;
  std::size_t body = 0;  // offset of the first byte after the DATA line
  int line_number = 0;   // the last header line read, which header errors name
  int record = 0;        // bytes of a binary record, once the fields are laid out
};

Error HeaderError(const std::string& name, const PcdHeader& header, const std::string& why) {
  return MakeError(name, ":", header.line_number, ": PCD header: ", why);
}

// Reads one header line's key and values into `header`.
void ReadHeaderLine(const std::string& line, const std::string& name, PcdHeader* header) {
  std::istringstream in(line);
  std::string key;
  in >> key;
  if (key == "FIELDS") {
    std::string f;
    while (in >> f) header->fields.push_back({f});
  } else if (key == "SIZE" || key == "COUNT") {
    int v = 0;
    auto& target = key == "SIZE" ? header->sizes : header->counts;
    while (in >> v) target.push_back(v);
  } else if (key == "TYPE") {
    char t = 0;
    while (in >> t) header->types.push_back(t);
  } else if (key == "WIDTH") {
    in >> header->width;
  } else if (key == "HEIGHT") {
    in >> header->height;
  } else if (key == "POINTS") {
    in >> header->points;
  } else if (key == "DATA") {
    in >> header->data;
  } else if (key != "VERSION" && key != "VIEWPOINT") {
    throw HeaderError(name, *header, "unknown line '" + key + "'");
  }
}

// Reads the header's lines up to and including DATA.
PcdHeader ReadHeaderLines(const std::string& bytes, const std::string& name) {
  PcdHeader header;
  std::size_t pos = 0;
  while (header.data.empty()) {
    if (pos >= bytes.size()) throw HeaderError(name, header, "ends before its DATA line");
    const std::size_t eol = bytes.find('\n', pos);
    const std::string line =
        bytes.substr(pos, eol == std::string::npos ? std::string::npos : eol - pos);
    pos = eol == std::string::npos ? bytes.size() : eol + 1;
    ++header.line_number;
    if (line.empty() || line[0] == '#') continue;
    ReadHeaderLine(line, name, &header);
  }
  header.body = pos;
  return header;
}

// Checks that FIELDS, SIZE, TYPE, COUNT, WIDTH, HEIGHT and POINTS agree.
void CheckHeaderCounts(const std::string& name, PcdHeader* header) {
  const std::size_t n = header->fields.size();
  if (n == 0) throw HeaderError(name, *header, "no FIELDS");
  if (header->sizes.size() != n || header->types.size() != n) {
    throw HeaderError(name, *header, "FIELDS, SIZE and TYPE have different lengths");
  }
  if (header->counts.empty()) header->counts.assign(n, 1);
  if (header->counts.size() != n) {
    throw HeaderError(name, *header, "COUNT and FIELDS have different lengths");
  }
  for (const int c : header->counts) {
    if (c != 1) throw HeaderError(name, *header, "fields with COUNT > 1 are not supported");
  }
  const long width = header->width, height = header->height, points = header->points;
  if (width < 0 || height < 0 || points < 0) {
    throw HeaderError(name, *header, "WIDTH, HEIGHT and POINTS are required");
  }
  if (width != 0 && height > points / width) {
    throw HeaderError(name, *header, "WIDTH x HEIGHT differs from POINTS");
  }
  if (width * height != points)
    throw HeaderError(name, *header, "WIDTH x HEIGHT differs from POINTS");
}

// Gives each field its size, type and offset in a binary record, refusing the ones not read.
void LayOutFields(const std::string& name, PcdHeader* header) {
  int record = 0;
  for (std::size_t i = 0; i < header->fields.size(); ++i) {
    const int size = header->sizes[i];
    const char type = header->types[i];
    const bool known = type == 'F'
                           ? (size == 4 || size == 8)
                           : (type == 'U' || type == 'I') && (size == 1 || size == 2 || size == 4);
    if (!known) {
      throw HeaderError(name, *header,
                        "field '" + header->fields[i].name + "': TYPE " + std::string(1, type) +
                            " SIZE " + std::to_string(size) +
                            " is not supported (F 4|8, U or I 1|2|4)");
    }
    Field& f = header->fields[i];
    f.size = size;
    f.type = type;
    f.count = header->counts[i];
    f.offset = record;
    record += size * header->counts[i];
  }
  header->record = record;
}

const Field* FindField(const std::vector<Field>& fields, const char* field) {
  for (const Field& f : fields) {
    if (f.name == field) return &f;
  }
  return nullptr;
}

// The fields a point is made of; null where the file has no such field.
struct CloudFields {
  const Field* x = nullptr;
  const Field* y = nullptr;
  const Field* z = nullptr;
  const Field* intensity = nullptr;
  const Field* rgb = nullptr;  // stands in for intensity in OPV2V's files
  const Field* ring = nullptr;
  const Field* time = nullptr;
  const Field* label = nullptr;
};

// Finds the fields a point is read from and checks that coordinates, intensity and time are F 4.
CloudFields FindCloudFields(const std::string& name, const PcdHeader& header) {
  const std::vector<Field>& fields = header.fields;
  CloudFields f;
  f.x = FindField(fields, "x");
  f.y = FindField(fields, "y");
  f.z = FindField(fields, "z");
  if (f.x == nullptr || f.y == nullptr || f.z == nullptr) {
    throw HeaderError(name, header, "needs fields x, y and z");
  }
  for (const Field* g :
       {f.x, f.y, f.z, FindField(fields, "intensity"), FindField(fields, "time")}) {
    if (g != nullptr && (g->type != 'F' || g->size != 4)) {
      throw HeaderError(name, header, "field '" + g->name + "' must be F 4");
    }
  }
  f.intensity = FindField(fields, "intensity");
  // OPV2V (written by Open3D) keeps intensity in the red byte of a packed "rgb" field.
  f.rgb = f.intensity == nullptr ? FindField(fields, "rgb") : nullptr;
  return f;
}

// Reads one field of one binary record, starting at `base`, as a double.
double BinaryValue(const char* base, const Field& f) {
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
}

// The intensity a packed rgb stands for: its red byte.
float RedOf(std::uint32_t packed) { return static_cast<float>((packed >> 16) & 0xffu) / 255.0f; }

// Adds point `point` (1-based, for errors) of intensity `intensity`; `at` gives a field's value.
template <typename At>
void AddPoint(const CloudFields& f, At at, float intensity, std::size_t point,
              const std::string& name, PointCloud* cloud) {
  cloud->Add(static_cast<float>(at(f.x)), static_cast<float>(at(f.y)), static_cast<float>(at(f.z)),
             intensity, f.ring ? FieldInteger<std::uint16_t>(at(f.ring), "ring", point, name) : 0,
             f.time ? static_cast<float>(at(f.time)) : 0.0f,
             f.label ? FieldInteger<std::int32_t>(at(f.label), "label", point, name) : 0);
}

void ReadBinaryBody(const std::string& bytes, const PcdHeader& header, const CloudFields& f,
                    const std::string& name, PointCloud* cloud) {
  const std::size_t n = static_cast<std::size_t>(header.points);
  const std::size_t pos = header.body;
  const int record = header.record;
  if (bytes.size() - pos != n * static_cast<std::size_t>(record)) {
    throw MakeError(name, ": PCD body has ", bytes.size() - pos, " bytes but the header promises ",
                    n, " points of ", record, " bytes");
  }
  for (std::size_t i = 0; i < n; ++i) {
    const char* base = bytes.data() + pos + i * record;
    auto at = [base](const Field* field) { return BinaryValue(base, *field); };
    float intensity = f.intensity ? static_cast<float>(at(f.intensity)) : 0.0f;
    if (f.rgb != nullptr) {
      std::uint32_t packed = 0;
      std::memcpy(&packed, base + f.rgb->offset, 4);  // the bits, whatever TYPE says
      intensity = RedOf(packed);
    }
    AddPoint(f, at, intensity, i + 1, name, cloud);
  }
}

// Reads the numbers of ASCII row `row_number` (1-based) from `p` into `row`; returns where the
// row's line ends.
const char* ReadAsciiRow(const char* p, const char* end, std::size_t row_number,
                         const std::string& name, std::vector<double>* row) {
  for (std::size_t k = 0; k < row->size(); ++k) {
    char* next = nullptr;
    (*row)[k] = std::strtod(p, &next);
    if (next == p) {
      throw MakeError(name, ": PCD row ", row_number, ": expected ", row->size(), " numbers");
    }
    p = next;
  }
  while (p < end && (*p == ' ' || *p == '\r')) ++p;
  if (p < end && *p != '\n') {
    throw MakeError(name, ": PCD row ", row_number, ": more values than the ", row->size(),
                    " fields");
  }
  return p;
}

// The bits of an ASCII row's packed rgb, written as a float or as an integer.
std::uint32_t AsciiPackedRgb(const Field& rgb, double value, std::size_t row_number,
                             const std::string& name) {
  std::uint32_t packed = 0;
  if (rgb.type == 'F') {
    const float bits = static_cast<float>(value);
    std::memcpy(&packed, &bits, 4);
  } else {
    packed = rgb.type == 'U' ? FieldInteger<std::uint32_t>(value, "rgb", row_number, name)
                             : static_cast<std::uint32_t>(
                                   FieldInteger<std::int32_t>(value, "rgb", row_number, name));
  }
  return packed;
}

void ReadAsciiBody(const std::string& bytes, const PcdHeader& header, const CloudFields& f,
                   const std::string& name, PointCloud* cloud) {
  const std::size_t n = static_cast<std::size_t>(header.points);
  const Field* fields = header.fields.data();
  std::vector<double> row(header.fields.size());
  auto at = [&](const Field* field) { return row[field - fields]; };
  std::size_t read = 0;
  const char* p = bytes.data() + header.body;
  const char* end = bytes.data() + bytes.size();
  while (p < end) {
    while (p < end && (*p == ' ' || *p == '\r')) ++p;
    if (p < end && *p == '\n') {
      ++p;
      continue;
    }
    if (p >= end) break;
    if (read == n) throw MakeError(name, ": PCD body has more rows than POINTS ", n);
    p = ReadAsciiRow(p, end, read + 1, name, &row);
    float intensity = f.intensity ? static_cast<float>(at(f.intensity)) : 0.0f;
    if (f.rgb != nullptr) intensity = RedOf(AsciiPackedRgb(*f.rgb, at(f.rgb), read + 1, name));
    AddPoint(f, at, intensity, read + 1, name, cloud);
    ++read;
  }
  if (read != n) throw MakeError(name, ": PCD body has ", read, " rows but POINTS is ", n);
}

// LiDAR returns are dense: a NaN or infinite coordinate is a broken file, not a point.
void CheckFinite(const PointCloud& cloud, const std::string& name) {
  for (std::size_t i = 0; i < cloud.size(); ++i) {
    if (!std::isfinite(cloud.x[i]) || !std::isfinite(cloud.y[i]) || !std::isfinite(cloud.z[i])) {
      throw MakeError(name, ": PCD point ", i + 1, " has a non-finite coordinate (", cloud.x[i],
                      ", ", cloud.y[i], ", ", cloud.z[i],
                      "); expected a dense cloud of finite x y z");
    }
  }
}

}  // namespace

PointCloud ReadPcd(const std::string& path) { return DecodePcd(ReadFileOrThrow(path), path); }

PointCloud DecodePcd(const std::string& bytes, const std::string& name) {
  PcdHeader header = ReadHeaderLines(bytes, name);
  CheckHeaderCounts(name, &header);
  LayOutFields(name, &header);
  CloudFields fields = FindCloudFields(name, header);

  // Memory is set aside only for the rows the body can hold (an ASCII row takes at least two bytes
  // per field, "0 0 0\n"; a binary one `record` bytes): a header promising 10^12 points is an
  // error below, not an allocation failure here.
  const std::size_t n = static_cast<std::size_t>(header.points);
  const std::size_t min_row =
      header.data == "binary" ? static_cast<std::size_t>(header.record) : 2 * header.fields.size();
  PointCloud cloud;
  cloud.Reserve(std::min(n, (bytes.size() - header.body) / min_row));
  if (fields.rgb != nullptr && fields.rgb->size != 4) {
    throw HeaderError(name, header, "field 'rgb' must have SIZE 4");
  }
  fields.ring = FindField(header.fields, "ring");
  fields.time = FindField(header.fields, "time");
  fields.label = FindField(header.fields, "label");
  if (header.data == "binary") {
    ReadBinaryBody(bytes, header, fields, name, &cloud);
  } else if (header.data == "ascii") {
    ReadAsciiBody(bytes, header, fields, name, &cloud);
  } else {
    throw HeaderError(name, header,
                      "DATA '" + header.data + "' is not supported (ascii or binary)");
  }
  CheckFinite(cloud, name);
  return cloud;
}

}  // namespace codiff::lidar
