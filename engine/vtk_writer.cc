#include "engine/vtk_writer.h"

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <sstream>

namespace drum::engine {

namespace {

// One data array of a .vtp file: Float64 or Int64 values, `components` per tuple.
struct DataArray {
  std::string name;  // empty: the Points array
  int components = 1;
  std::vector<double> f64;
  std::vector<int64_t> i64;

  bool is_int() const { return f64.empty(); }
  size_t bytes() const { return is_int() ? i64.size() * 8 : f64.size() * 8; }
};

// A PolyData piece: sections of arrays, written as ASCII or with binary
// appended data (every array's bytes after the XML, each block led by its
// UInt64 byte count, offsets counted from the '_' marker).
class VtpPiece {
 public:
  struct Section {
    std::string tag;    // Points, PointData, CellData, Verts, Polys
    std::string attrs;  // e.g. Scalars="radius"
    std::vector<DataArray> arrays;
  };

  VtpPiece(VtkFormat format, size_t points, size_t verts, size_t polys)
      : format_(format), points_(points), verts_(verts), polys_(polys) {}

  void Add(Section s) { sections_.push_back(std::move(s)); }

  Status WriteTo(const std::string& path) const {
    std::ofstream out(path, std::ios::binary);
    if (!out) return Status::Unavailable("cannot write " + path);
    out.precision(9);  // ASCII: 1e-12 m at the drum's scale; binary keeps every bit
    out << "<?xml version=\"1.0\"?>\n<VTKFile type=\"PolyData\" version=\"1.0\" "
           "byte_order=\"LittleEndian\" header_type=\"UInt64\">\n"
        << "<PolyData><Piece NumberOfPoints=\"" << points_ << "\" NumberOfVerts=\"" << verts_
        << "\" NumberOfLines=\"0\" NumberOfStrips=\"0\" NumberOfPolys=\"" << polys_ << "\">\n";
    uint64_t offset = 0;
    for (const Section& s : sections_) {
      out << '<' << s.tag << (s.attrs.empty() ? "" : " ") << s.attrs << ">\n";
      for (const DataArray& a : s.arrays) {
        out << "<DataArray type=\"" << (a.is_int() ? "Int64" : "Float64") << '"';
        if (!a.name.empty()) out << " Name=\"" << a.name << '"';
        if (a.components != 1) out << " NumberOfComponents=\"" << a.components << '"';
        if (format_ == VtkFormat::kBinary) {
          out << " format=\"appended\" offset=\"" << offset << "\"/>\n";
          offset += 8 + a.bytes();
          continue;
        }
        out << " format=\"ascii\">\n";
        const size_t n = a.is_int() ? a.i64.size() : a.f64.size();
        for (size_t k = 0; k < n; ++k) {
          if (a.is_int()) {
            out << a.i64[k];
          } else {
            out << a.f64[k];
          }
          out << ((k + 1) % a.components == 0 ? '\n' : ' ');
        }
        out << "</DataArray>\n";
      }
      out << "</" << s.tag << ">\n";
    }
    out << "</Piece></PolyData>\n";
    if (format_ == VtkFormat::kBinary) {
      out << "<AppendedData encoding=\"raw\">\n_";
      for (const Section& s : sections_) {
        for (const DataArray& a : s.arrays) {
          const uint64_t n = a.bytes();  // little-endian: x86-64 stores it so
          out.write(reinterpret_cast<const char*>(&n), sizeof n);
          const void* data = a.is_int() ? static_cast<const void*>(a.i64.data())
                                        : static_cast<const void*>(a.f64.data());
          out.write(static_cast<const char*>(data), static_cast<std::streamsize>(n));
        }
      }
      out << "\n</AppendedData>\n";
    }
    out << "</VTKFile>\n";
    if (!out) return Status::Unavailable("short write to " + path);
    return Status::Ok();
  }

 private:
  VtkFormat format_;
  size_t points_, verts_, polys_;
  std::vector<Section> sections_;
};

DataArray Vectors(const std::string& name, const std::vector<ParticleState>& ps,
                  Vec3 ParticleState::*member) {
  DataArray a{name, 3, {}, {}};
  a.f64.reserve(3 * ps.size());
  for (const ParticleState& p : ps) {
    const Vec3& v = p.*member;
    a.f64.insert(a.f64.end(), {v.x, v.y, v.z});
  }
  return a;
}

std::string Numbered(const char* stem, int index) {
  char name[64];
  std::snprintf(name, sizeof name, "%s_%06d.vtp", stem, index);
  return name;
}

}  // namespace

StatusOr<VtkFormat> ParseVtkFormat(const std::string& name, const std::string& field) {
  if (name == "ascii") return VtkFormat::kAscii;
  if (name == "binary") return VtkFormat::kBinary;
  return Status::InvalidArgument(field + ": value \"" + name +
                                 "\" is not allowed; allowed: ascii, binary");
}

Status VtkSeriesWriter::Write(double time, double radius, const std::vector<ParticleState>& ps) {
  std::error_code ec;
  std::filesystem::create_directories(dir_, ec);
  const std::string name = Numbered("snapshot", count());
  const size_t n = ps.size();
  VtpPiece piece(options_.format, n, n, 0);
  piece.Add({"Points", "", {Vectors("", ps, &ParticleState::position)}});
  DataArray ids{"id", 1, {}, {}}, radii{"radius", 1, std::vector<double>(n, radius), {}};
  DataArray connectivity{"connectivity", 1, {}, {}}, offsets{"offsets", 1, {}, {}};
  for (size_t i = 0; i < n; ++i) {
    ids.i64.push_back(static_cast<int64_t>(i));
    connectivity.i64.push_back(static_cast<int64_t>(i));
    offsets.i64.push_back(static_cast<int64_t>(i + 1));
  }
  piece.Add({"PointData",
             "Scalars=\"radius\" Vectors=\"velocity\"",
             {std::move(ids), std::move(radii), Vectors("velocity", ps, &ParticleState::velocity),
              Vectors("angular_velocity", ps, &ParticleState::angular_velocity)}});
  piece.Add({"Verts", "", {std::move(connectivity), std::move(offsets)}});
  if (Status st = piece.WriteTo(dir_ + "/" + name); !st.ok()) return st;
  if (options_.drum) {
    if (Status st = WriteDrum(time, Numbered("drum", count())); !st.ok()) return st;
  }
  entries_.emplace_back(time, name);
  return WriteIndex();
}

// The drum at `time`: ring points at both caps, rotated by Omega t about +x.
Status VtkSeriesWriter::WriteDrum(double time, const std::string& name) const {
  const DrumWalls& w = *options_.drum;
  const double offset = w.AxialOffset(time);
  const double phase = w.omega * time;  // rad
  const int s = kSegments;
  DataArray points{"", 3, {}, {}};
  for (const double x : {w.LeftCapX(offset), w.RightCapX(offset)}) {
    for (int k = 0; k < s; ++k) {
      const double theta = phase + 2 * std::numbers::pi * k / s;
      points.f64.insert(points.f64.end(),
                        {x, w.radius * std::cos(theta), w.radius * std::sin(theta)});
    }
  }
  DataArray connectivity{"connectivity", 1, {}, {}}, offsets{"offsets", 1, {}, {}};
  DataArray segment{"segment", 1, {}, {}}, wall{"wall", 1, {}, {}};
  int64_t end = 0;
  for (int k = 0; k < s; ++k) {  // the cylinder's quads
    const int64_t a = k, b = (k + 1) % s;
    connectivity.i64.insert(connectivity.i64.end(), {a, b, s + b, s + a});
    offsets.i64.push_back(end += 4);
    segment.i64.push_back(k);
    wall.i64.push_back(kCylinder);
  }
  for (int cap = 0; cap < 2; ++cap) {  // left, then right cap
    for (int k = 0; k < s; ++k) connectivity.i64.push_back(cap * s + k);
    offsets.i64.push_back(end += s);
    segment.i64.push_back(-1 - cap);
    wall.i64.push_back(cap == 0 ? kLeftCap : kRightCap);
  }
  VtpPiece piece(options_.format, 2 * s, 0, s + 2);
  piece.Add({"Points", "", {std::move(points)}});
  piece.Add({"CellData", "Scalars=\"segment\"", {std::move(segment), std::move(wall)}});
  piece.Add({"Polys", "", {std::move(connectivity), std::move(offsets)}});
  return piece.WriteTo(dir_ + "/" + name);
}

Status VtkSeriesWriter::WriteIndex() const {
  const std::string path = dir_ + "/snapshots.pvd";
  std::ofstream pvd(path);
  pvd.precision(17);
  pvd << "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\">\n<Collection>\n";
  for (size_t k = 0; k < entries_.size(); ++k) {
    const auto& [t, file] = entries_[k];
    pvd << "<DataSet timestep=\"" << t << "\" part=\"0\" file=\"" << file << "\"/>\n";
    if (options_.drum) {
      pvd << "<DataSet timestep=\"" << t << "\" part=\"1\" file=\""
          << Numbered("drum", static_cast<int>(k)) << "\"/>\n";
    }
  }
  pvd << "</Collection>\n</VTKFile>\n";
  if (!pvd) return Status::Unavailable("cannot write " + path);
  return Status::Ok();
}

}  // namespace drum::engine
