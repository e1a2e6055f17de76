#include "engine/vtk_writer.h"

#include <cstdio>
#include <filesystem>
#include <fstream>

namespace drum::engine {

Status VtkSeriesWriter::Write(double time, double radius, const std::vector<ParticleState>& ps) {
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
      << "<DataArray type=\"Float64\" Name=\"radius\" format=\"ascii\">\n";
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
  entries_.emplace_back(time, name);
  std::ofstream pvd(dir_ + "/snapshots.pvd");
  pvd << "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\">\n<Collection>\n";
  for (const auto& [t, file] : entries_) {
    pvd << "<DataSet timestep=\"" << t << "\" part=\"0\" file=\"" << file << "\"/>\n";
  }
  pvd << "</Collection>\n</VTKFile>\n";
  if (!pvd) return Status::Unavailable("cannot write " + dir_ + "/snapshots.pvd");
  return Status::Ok();
}

}  // namespace drum::engine
