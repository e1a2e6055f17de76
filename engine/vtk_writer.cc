#include "engine/vtk_writer.h"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>

namespace drum::engine {

namespace {

// "drum/drum_NNNNNN.vtp" for "snapshot_NNNNNN.vtp" (relative to the series' folder).
std::string DrumFileOf(const std::string& snapshot_file) {
  return "drum/drum_" + snapshot_file.substr(snapshot_file.find('_') + 1);
}

// The drum at time t: cylinder, caps and a seam line (see the header).
Status WriteDrum(const std::string& path, double t, const DrumWalls& w) {
  constexpr int kSegments = 48;
  const double offset = w.AxialOffset(t);
  const double x0 = w.cylinder_axial_sign * offset - w.half_length;
  const double x1 = w.cylinder_axial_sign * offset + w.half_length;
  const double left = w.LeftCapX(offset), right = w.RightCapX(offset);
  const double turn = w.omega * t;  // rad about +x
  std::ofstream out(path);
  if (!out) return Status::Unavailable("cannot write " + path);
  out.precision(9);
  // Points: cylinder rings at x0 and x1 (2 x kSegments), cap rings at left and right.
  const int points = 4 * kSegments;
  out << "<?xml version=\"1.0\"?>\n<VTKFile type=\"PolyData\" version=\"0.1\" "
         "byte_order=\"LittleEndian\">\n<PolyData><Piece NumberOfPoints=\""
      << points << "\" NumberOfVerts=\"0\" NumberOfLines=\"1\" NumberOfStrips=\"0\" "
      << "NumberOfPolys=\"" << kSegments + 2 << "\">\n"
      << "<Points><DataArray type=\"Float64\" NumberOfComponents=\"3\" format=\"ascii\">\n";
  for (double x : {x0, x1, left, right}) {
    for (int k = 0; k < kSegments; ++k) {
      const double phi = turn + 2 * 3.14159265358979323846 * k / kSegments;
      out << x << ' ' << w.radius * std::cos(phi) << ' ' << w.radius * std::sin(phi) << '\n';
    }
  }
  out << "</DataArray></Points>\n<CellData Scalars=\"part\">\n"
         "<DataArray type=\"Int32\" Name=\"part\" format=\"ascii\">\n3\n";  // lines first
  for (int k = 0; k < kSegments; ++k) out << "0\n";
  out << "1\n2\n</DataArray>\n</CellData>\n";
  out << "<Lines><DataArray type=\"Int64\" Name=\"connectivity\" format=\"ascii\">\n0 " << kSegments
      << "\n</DataArray>\n<DataArray type=\"Int64\" Name=\"offsets\" "
      << "format=\"ascii\">\n2\n</DataArray></Lines>\n";
  out << "<Polys><DataArray type=\"Int64\" Name=\"connectivity\" format=\"ascii\">\n";
  for (int k = 0; k < kSegments; ++k) {
    const int k1 = (k + 1) % kSegments;
    out << k << ' ' << k1 << ' ' << kSegments + k1 << ' ' << kSegments + k << '\n';
  }
  for (int cap = 2; cap <= 3; ++cap) {
    for (int k = 0; k < kSegments; ++k)
      out << cap * kSegments + k << (k + 1 < kSegments ? ' ' : '\n');
  }
  out << "</DataArray>\n<DataArray type=\"Int64\" Name=\"offsets\" format=\"ascii\">\n";
  for (int k = 1; k <= kSegments; ++k) out << 4 * k << '\n';
  out << 4 * kSegments + kSegments << '\n' << 4 * kSegments + 2 * kSegments << '\n';
  out << "</DataArray></Polys>\n</Piece></PolyData>\n</VTKFile>\n";
  if (!out) return Status::Unavailable("short write to " + path);
  return Status::Ok();
}

}  // namespace

Status VtkSeriesWriter::Write(double time, double radius, const std::vector<ParticleState>& ps,
                              const DrumWalls& walls) {
  std::error_code ec;
  std::filesystem::create_directories(dir_, ec);
  char name[64];
  std::snprintf(name, sizeof name, "snapshot_%06d.vtp", count());
  std::ofstream out(dir_ + "/" + name);
  if (!out) return Status::Unavailable("cannot write " + dir_ + "/" + name);
  out.precision(9);
  out << "<?xml version=\"1.0\"?>\n<VTKFile type=\"PolyData\" version=\"0.1\" "
         "byte_order=\"LittleEndian\">\n"
      << "<PolyData><Piece NumberOfPoints=\"" << ps.size() << "\" NumberOfVerts=\"" << ps.size()
      << "\" NumberOfLines=\"0\" "
      << "NumberOfStrips=\"0\" NumberOfPolys=\"0\">\n<Points><DataArray type=\"Float64\" "
         "NumberOfComponents=\"3\" format=\"ascii\">\n";
  for (const auto& p : ps)
    out << p.position.x << ' ' << p.position.y << ' ' << p.position.z << '\n';
  out << "</DataArray></Points>\n<PointData Scalars=\"radius\" Vectors=\"velocity\">\n"
      << "<DataArray type=\"Int64\" Name=\"id\" format=\"ascii\">\n";
  for (size_t i = 0; i < ps.size(); ++i) out << i << '\n';
  out << "</DataArray>\n<DataArray type=\"Float64\" Name=\"radius\" format=\"ascii\">\n";
  for (size_t i = 0; i < ps.size(); ++i) out << radius << '\n';
  out << "</DataArray>\n<DataArray type=\"Float64\" Name=\"velocity\" NumberOfComponents=\"3\" "
         "format=\"ascii\">\n";
  for (const auto& p : ps)
    out << p.velocity.x << ' ' << p.velocity.y << ' ' << p.velocity.z << '\n';
  out << "</DataArray>\n<DataArray type=\"Float64\" Name=\"angular_velocity\" "
         "NumberOfComponents=\"3\" format=\"ascii\">\n";
  for (const auto& p : ps)
    out << p.angular_velocity.x << ' ' << p.angular_velocity.y << ' ' << p.angular_velocity.z
        << '\n';
  out << "</DataArray>\n</PointData>\n<Verts><DataArray type=\"Int64\" Name=\"connectivity\" "
         "format=\"ascii\">\n";
  for (size_t i = 0; i < ps.size(); ++i) out << i << '\n';
  out << "</DataArray>\n<DataArray type=\"Int64\" Name=\"offsets\" format=\"ascii\">\n";
  for (size_t i = 0; i < ps.size(); ++i) out << i + 1 << '\n';
  out << "</DataArray></Verts>\n</Piece></PolyData>\n</VTKFile>\n";
  if (!out) return Status::Unavailable("short write to " + dir_ + "/" + name);
  std::filesystem::create_directories(dir_ + "/drum", ec);
  DRUM_RETURN_IF_ERROR(WriteDrum(dir_ + "/" + DrumFileOf(name), time, walls));
  entries_.emplace_back(time, name);
  std::ofstream pvd(dir_ + "/snapshots.pvd");
  pvd << "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\">\n<Collection>\n";
  for (const auto& [t, file] : entries_) {
    pvd << "<DataSet timestep=\"" << t << "\" part=\"0\" file=\"" << file << "\"/>\n";
    pvd << "<DataSet timestep=\"" << t << "\" part=\"1\" file=\"" << DrumFileOf(file) << "\"/>\n";
  }
  pvd << "</Collection>\n</VTKFile>\n";
  if (!pvd) return Status::Unavailable("cannot write " + dir_ + "/snapshots.pvd");
  return Status::Ok();
}

}  // namespace drum::engine
