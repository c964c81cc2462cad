#include "lidar/sensor_model.h"

#include <algorithm>
#include <cmath>

#include "sim/base/error.h"

namespace codiff::lidar {

namespace {

std::vector<double> Linspace(double lo, double hi, int n) {
  std::vector<double> out(n);
  for (int i = 0; i < n; ++i) out[i] = n == 1 ? lo : lo + (hi - lo) * i / (n - 1);
  return out;
}

std::vector<double> Concat(std::vector<double> a, const std::vector<double>& b) {
  a.insert(a.end(), b.begin(), b.end());
  return a;
}

SensorModel Catalog(const std::string& name) {
  SensorModel m;
  m.name = name;
  if (name == "vlp16") {
    // Velodyne VLP-16: 16 beams -15..+15 in 2° steps; 0.2° azimuth at 10 Hz; 100 m; ±3 cm.
    m.elevations_deg = Linspace(-15, 15, 16);
    m.columns = 1800;
    m.max_range = 100;
    m.range_noise = 0.03;
  } else if (name == "hdl32") {
    // Velodyne HDL-32E: 32 beams -30.67..+10.67 in 1.33° steps; ~695k pts/s; 100 m; < 2 cm.
    m.elevations_deg = Linspace(-30.67, 10.67, 32);
    m.columns = 2170;
    m.max_range = 100;
    m.range_noise = 0.02;
  } else if (name == "hdl64") {
    // Velodyne HDL-64E (one unit's calibration): lower block 32 lasers -24.71..-8.95 (~0.51°),
    // upper block 32 lasers -8.52..+2.02 (~0.34°); 2048 columns at 10 Hz; 120 m; ~2 cm.
    m.elevations_deg = Concat(Linspace(-24.71, -8.95, 32), Linspace(-8.52, 2.02, 32));
    m.columns = 2048;
    m.max_range = 120;
    m.range_noise = 0.02;
  } else if (name == "vls128") {
    // Velodyne VLS-128 (approximate table): -25..+15 with a dense 0.11° band between -6.5 and
    // +4.8 (103 beams), 15 sparser beams below it and 10 above; 1800 columns; 245 m; ~3 cm.
    m.elevations_deg =
        Concat(Concat(Linspace(-25, -7.6, 15), Linspace(-6.5, 4.72, 103)), Linspace(5.8, 15, 10));
    m.columns = 1800;
    m.max_range = 245;
    m.range_noise = 0.03;
  } else if (name == "os1-64" || name == "os1-128") {
    // Ouster OS1: uniform vertical FOV of about +21..-21.5°; 1024 or 2048 columns; 120 m; ~3 cm.
    m.elevations_deg = Linspace(-21.5, 21, name == "os1-64" ? 64 : 128);
    m.columns = 2048;
    m.max_range = 120;
    m.range_noise = 0.03;
  }
  return m;
}

}  // namespace

std::vector<std::string> SensorNames() {
  return {"vlp16", "hdl32", "hdl64", "vls128", "os1-64", "os1-128", "generic"};
}

SensorModel MakeSensor(const sim::SensorConfig& c, const std::string& field) {
  const std::vector<std::string> names = SensorNames();
  if (std::find(names.begin(), names.end(), c.model) == names.end()) {
    std::string list;
    for (const auto& n : names) list += (list.empty() ? "" : " | ") + n;
    throw MakeError("'", field, ".model': unknown sensor '", c.model, "' (known: ", list, ")");
  }
  SensorModel m;
  if (c.model == "generic") {
    m.name = "generic";
    if (!c.elevations.empty()) {
      m.elevations_deg = c.elevations;
    } else {
      if (c.channels < 1) throw MakeError("'", field, ".channels': expected at least 1 channel");
      if (!(c.fov_up > c.fov_down)) {
        throw MakeError("'", field, ".fov_up': expected fov_up > fov_down");
      }
      m.elevations_deg = Linspace(c.fov_down, c.fov_up, c.channels);
    }
    m.columns = 1024;
  } else {
    m = Catalog(c.model);
  }
  if (c.columns != 0) m.columns = c.columns;
  if (c.rate != 0) m.rate = c.rate;
  if (c.max_range != 0) m.max_range = c.max_range;
  if (c.min_range != 0) m.min_range = c.min_range;
  if (c.range_noise >= 0) m.range_noise = c.range_noise;

  for (std::size_t i = 0; i < m.elevations_deg.size(); ++i) {
    const double e = m.elevations_deg[i];
    if (!std::isfinite(e) || e <= -90 || e >= 90) {
      throw MakeError("'", field, ".elevations[", i, "]': expected an angle in (-90, 90) degrees");
    }
    if (i > 0 && !(e > m.elevations_deg[i - 1])) {
      throw MakeError("'", field, ".elevations[", i, "]': the beam table must rise strictly");
    }
  }
  if (m.elevations_deg.empty()) throw MakeError("'", field, ".elevations': empty beam table");
  if (m.columns < 1 || m.columns > 100000) {
    throw MakeError("'", field, ".columns': expected 1..100000 columns per revolution, got ",
                    m.columns);
  }
  if (!(m.rate > 0 && m.rate <= 100)) throw MakeError("'", field, ".rate': expected (0, 100] Hz");
  if (!(m.min_range >= 0 && m.max_range > m.min_range)) {
    throw MakeError("'", field, ".max_range': expected max_range > min_range >= 0");
  }
  if (!(m.range_noise >= 0 && m.range_noise < 1)) {
    throw MakeError("'", field, ".range_noise': expected [0, 1) m");
  }
  return m;
}

}  // namespace codiff::lidar
