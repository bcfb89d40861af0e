// Stanford PLY: reader for ascii, binary_little_endian and binary_big_endian
// with any element/property layout (unknown elements and properties, lists
// included, are skipped), and writer.
//
// Read: element "vertex" with x, y, z (any scalar type) and optionally a
// texture coordinate pair (u,v / s,t / texture_u,texture_v / texture_s,
// texture_t), made per-corner; element "face" with a list "vertex_indices" or
// "vertex_index" (any count and index types) and optionally a list "texcoord"
// of 2 values per corner (MeshLab's per-corner uvs).
// Write: per-vertex u,v when every vertex has one uv; "texcoord" otherwise.
#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <string>
#include <utility>
#include <vector>

#include "io/formats.h"

namespace qmap::io {

namespace {

enum class Type : unsigned char { Int8, UInt8, Int16, UInt16, Int32, UInt32, Float32, Float64 };

std::size_t type_size(Type t) {
  switch (t) {
    case Type::Int8:
    case Type::UInt8:
      return 1;
    case Type::Int16:
    case Type::UInt16:
      return 2;
    case Type::Int32:
    case Type::UInt32:
    case Type::Float32:
      return 4;
    case Type::Float64:
      return 8;
  }
  return 1;
}

bool parse_type(std::string_view s, Type& t) {
  struct Name {
    std::string_view name;
    Type type;
  };
  static constexpr Name kNames[] = {
      {"char", Type::Int8},      {"int8", Type::Int8},       {"uchar", Type::UInt8},
      {"uint8", Type::UInt8},    {"short", Type::Int16},     {"int16", Type::Int16},
      {"ushort", Type::UInt16},  {"uint16", Type::UInt16},   {"int", Type::Int32},
      {"int32", Type::Int32},    {"uint", Type::UInt32},     {"uint32", Type::UInt32},
      {"float", Type::Float32},  {"float32", Type::Float32}, {"double", Type::Float64},
      {"float64", Type::Float64}};
  for (const Name& n : kNames)
    if (s == n.name) {
      t = n.type;
      return true;
    }
  return false;
}

// What a property means to us.
enum class Role : unsigned char { Skip, X, Y, Z, U, V, FaceIndices, FaceTexcoord };

struct Property {
  std::string name;
  bool is_list = false;
  Type type = Type::Float32;      // scalar type, or list item type
  Type count_type = Type::UInt8;  // lists only
  Role role = Role::Skip;
};

struct Element {
  std::string name;
  std::uint64_t count = 0;
  std::size_t line = 0;
  std::vector<Property> props;
};

enum class Encoding { Ascii, BinaryLE, BinaryBE };

std::string at_line(std::size_t line) {
  return "line " + std::to_string(line);
}

// ---- value sources: the same element loop reads ascii and binary -----------

class BinarySource {
 public:
  BinarySource(std::string_view data, std::size_t pos, bool swap)
      : data_(data), pos_(pos), swap_(swap) {}

  // false when the data ends; the value is converted to double.
  bool scalar(Type t, double& out) {
    const std::size_t n = type_size(t);
    if (data_.size() - pos_ < n) return false;
    unsigned char b[8];
    std::memcpy(b, data_.data() + pos_, n);
    pos_ += n;
    if (swap_)
      for (std::size_t i = 0; i < n / 2; ++i) std::swap(b[i], b[n - 1 - i]);
    out = 0;
    switch (t) {
      case Type::Int8:
        out = static_cast<std::int8_t>(b[0]);
        break;
      case Type::UInt8:
        out = b[0];
        break;
      case Type::Int16: {
        std::int16_t v;
        std::memcpy(&v, b, 2);
        out = v;
        break;
      }
      case Type::UInt16: {
        std::uint16_t v;
        std::memcpy(&v, b, 2);
        out = v;
        break;
      }
      case Type::Int32: {
        std::int32_t v;
        std::memcpy(&v, b, 4);
        out = v;
        break;
      }
      case Type::UInt32: {
        std::uint32_t v;
        std::memcpy(&v, b, 4);
        out = v;
        break;
      }
      case Type::Float32: {
        float v;
        std::memcpy(&v, b, 4);
        out = v;
        break;
      }
      case Type::Float64: {
        double v;
        std::memcpy(&v, b, 8);
        out = v;
        break;
      }
    }
    return true;
  }

  bool skip(Type t, std::uint64_t n) {
    const std::uint64_t bytes_left = data_.size() - pos_;
    const std::size_t size = type_size(t);
    if (n > bytes_left / size) return false;
    pos_ += static_cast<std::size_t>(n * size);
    return true;
  }

  // Whether n values of type t could still follow (lets a huge list count
  // fail before its items are read one by one).
  bool could_hold(Type t, std::uint64_t n) const {
    return n <= (data_.size() - pos_) / type_size(t);
  }
  std::string where() const { return "byte offset " + std::to_string(pos_); }
  std::size_t trailing() const { return data_.size() - pos_; }

 private:
  std::string_view data_;
  std::size_t pos_;
  bool swap_;
};

class AsciiSource {
 public:
  AsciiSource(std::string_view data, std::size_t pos, std::size_t line)
      : tokens_(data, pos, line) {}

  bool scalar(Type, double& out) {
    std::string_view tok;
    if (!token(tok)) return false;
    if (!parse_double(tok, out))
      fail("parse_error",
           at_line(tokens_.line()) + ": cannot read " + excerpt(tok) + " as a number");
    return true;
  }

  bool skip(Type, std::uint64_t n) {
    std::string_view tok;
    for (std::uint64_t i = 0; i < n; ++i)
      if (!token(tok)) return false;
    return true;
  }

  bool could_hold(Type, std::uint64_t n) const { return n <= (tokens_.remaining() + 1) / 2; }
  std::string where() const { return at_line(tokens_.line()); }
  std::size_t trailing() const { return 0; }

 private:
  bool token(std::string_view& tok) { return tokens_.next(tok); }

  TextTokens tokens_;
};

// An integer-valued number (list counts and indices may have any type).
template <class Source>
bool read_integer(Source& src, Type t, long long& out) {
  double d = 0;
  if (!src.scalar(t, d)) return false;
  if (!(d >= -9.2e18 && d <= 9.2e18) || d != std::floor(d))
    fail("parse_error", src.where() + ": expected an integer, found " + std::to_string(d));
  out = static_cast<long long>(d);
  return true;
}

struct Header {
  Encoding encoding = Encoding::Ascii;
  std::vector<Element> elements;
  std::size_t data_start = 0;
  std::size_t data_line = 0;  // line number of the first data line (ascii)
};

Header parse_header(std::string_view bytes) {
  Header h;
  LineCursor lines(bytes);
  std::string_view line, tok;
  lines.next(line);
  if (trim(line) != "ply")
    fail("parse_error", "line 1: a PLY file starts with 'ply', found " + excerpt(line));
  bool have_format = false, ended = false;
  while (lines.next(line)) {
    const std::size_t ln = lines.line_number();
    std::string_view rest = line;
    if (!next_token(rest, tok)) continue;
    if (tok == "comment" || tok == "obj_info") continue;
    if (tok == "end_header") {
      ended = true;
      break;
    }
    if (tok == "format") {
      std::string_view f;
      next_token(rest, f);
      if (f == "ascii")
        h.encoding = Encoding::Ascii;
      else if (f == "binary_little_endian")
        h.encoding = Encoding::BinaryLE;
      else if (f == "binary_big_endian")
        h.encoding = Encoding::BinaryBE;
      else
        fail("parse_error", at_line(ln) + ": unknown PLY format " + excerpt(f));
      have_format = true;
    } else if (tok == "element") {
      Element e;
      std::string_view name, count;
      if (!next_token(rest, name) || !next_token(rest, count))
        fail("parse_error",
             at_line(ln) + ": expected 'element <name> <count>', found " + excerpt(line));
      bool overflow = false;
      if (!parse_count(count, e.count, overflow)) {
        if (overflow)
          fail("too_large", at_line(ln) + ": the PLY header declares " + excerpt(count) + " " +
                                excerpt(name) + " elements");
        fail("parse_error",
             at_line(ln) + ": cannot read " + excerpt(count) + " as an element count");
      }
      e.name = std::string(name);
      e.line = ln;
      h.elements.push_back(std::move(e));
    } else if (tok == "property") {
      if (h.elements.empty()) fail("parse_error", at_line(ln) + ": a property before any element");
      Property p;
      std::string_view t1, name;
      next_token(rest, t1);
      if (t1 == "list") {
        std::string_view ct, it;
        next_token(rest, ct);
        next_token(rest, it);
        if (!parse_type(ct, p.count_type) || !parse_type(it, p.type))
          fail("parse_error", at_line(ln) + ": unknown PLY list types in " + excerpt(line));
        p.is_list = true;
      } else if (!parse_type(t1, p.type)) {
        fail("parse_error", at_line(ln) + ": unknown PLY property type in " + excerpt(line));
      }
      if (!next_token(rest, name))
        fail("parse_error", at_line(ln) + ": property without a name: " + excerpt(line));
      p.name = std::string(name);
      h.elements.back().props.push_back(std::move(p));
    } else {
      fail("parse_error", at_line(ln) + ": unexpected PLY header line " + excerpt(line));
    }
  }
  if (!ended)
    fail("truncated", "the PLY header has no end_header line (the file ends at " +
                          at_line(lines.line_number()) + ")");
  if (!have_format) fail("parse_error", "the PLY header has no format line");
  h.data_start = lines.position();
  h.data_line = lines.line_number() + 1;
  return h;
}

// Assigns roles; returns the indices of the vertex and face elements (or -1).
void assign_roles(Header& h, int& vertex_el, int& face_el, bool& vertex_uv) {
  vertex_el = face_el = -1;
  vertex_uv = false;
  for (std::size_t i = 0; i < h.elements.size(); ++i) {
    Element& e = h.elements[i];
    if (e.name == "vertex" && vertex_el < 0) {
      vertex_el = static_cast<int>(i);
      static constexpr std::string_view kUv[][2] = {
          {"u", "v"}, {"s", "t"}, {"texture_u", "texture_v"}, {"texture_s", "texture_t"}};
      for (Property& p : e.props) {
        if (p.is_list) continue;
        if (p.name == "x") p.role = Role::X;
        if (p.name == "y") p.role = Role::Y;
        if (p.name == "z") p.role = Role::Z;
      }
      for (const auto& pair : kUv) {
        Property* pu = nullptr;
        Property* pv = nullptr;
        for (Property& p : e.props) {
          if (p.is_list) continue;
          if (p.name == pair[0]) pu = &p;
          if (p.name == pair[1]) pv = &p;
        }
        if (pu && pv) {
          pu->role = Role::U;
          pv->role = Role::V;
          vertex_uv = true;
          break;
        }
      }
      for (const char* axis : {"x", "y", "z"}) {
        bool found = false;
        for (const Property& p : e.props) found = found || (!p.is_list && p.name == axis);
        if (!found)
          fail("parse_error",
               at_line(e.line) + ": the PLY vertex element has no scalar property '" + axis + "'");
      }
    } else if (e.name == "face" && face_el < 0) {
      face_el = static_cast<int>(i);
      bool found = false;
      for (Property& p : e.props) {
        if (!p.is_list) continue;
        if (!found && (p.name == "vertex_indices" || p.name == "vertex_index")) {
          p.role = Role::FaceIndices;
          found = true;
        } else if (p.name == "texcoord") {
          p.role = Role::FaceTexcoord;
        }
      }
      if (!found && e.count > 0)
        fail("parse_error", at_line(e.line) +
                                ": the PLY face element has no list property 'vertex_indices' "
                                "or 'vertex_index'");
    }
  }
}

template <class Source>
void read_body(Source& src, const Header& h, int vertex_el, bool vertex_uv, ReadResult& result) {
  PolyMesh& mesh = result.mesh;
  const std::uint64_t nv = vertex_el >= 0 ? h.elements[vertex_el].count : 0;
  std::vector<Vec2> vertex_uvs;
  std::vector<Vec2> corner_uvs;  // from face "texcoord"
  std::size_t faces_with_texcoord = 0;
  bool face_has_texcoord_prop = false;
  std::vector<double> tc;

  for (std::size_t ei = 0; ei < h.elements.size(); ++ei) {
    const Element& e = h.elements[ei];
    const bool is_vertex = static_cast<int>(ei) == vertex_el;
    bool is_face = false;
    for (const Property& p : e.props) is_face = is_face || p.role == Role::FaceIndices;
    for (const Property& p : e.props) face_has_texcoord_prop |= p.role == Role::FaceTexcoord;
    if (e.props.empty()) continue;
    if (is_vertex) {
      mesh.positions.reserve(e.count);
      if (vertex_uv) vertex_uvs.reserve(e.count);
    }
    const auto truncated = [&](std::uint64_t k) {
      fail("truncated", "the PLY header declares " + std::to_string(e.count) + " '" + e.name +
                            "' elements but the file ends after " + std::to_string(k));
    };
    for (std::uint64_t k = 0; k < e.count; ++k) {
      double xyz[3] = {0, 0, 0}, uv[2] = {0, 0};
      std::size_t face_begin = mesh.corner_vertex.size();
      bool has_tc = false;
      for (const Property& p : e.props) {
        if (!p.is_list) {
          if (p.role == Role::Skip) {
            if (!src.skip(p.type, 1)) truncated(k);
            continue;
          }
          double value = 0;
          if (!src.scalar(p.type, value)) truncated(k);
          switch (p.role) {
            case Role::X:
              xyz[0] = value;
              break;
            case Role::Y:
              xyz[1] = value;
              break;
            case Role::Z:
              xyz[2] = value;
              break;
            case Role::U:
              uv[0] = value;
              break;
            case Role::V:
              uv[1] = value;
              break;
            default:
              break;
          }
          continue;
        }
        long long n = 0;
        if (!read_integer(src, p.count_type, n)) truncated(k);
        if (n < 0)
          fail("parse_error", src.where() + ": negative list length " + std::to_string(n) +
                                  " in '" + e.name + "' " + std::to_string(k));
        const std::uint64_t count = static_cast<std::uint64_t>(n);
        if (!src.could_hold(p.type, count)) truncated(k);
        if (p.role == Role::FaceIndices) {
          if (count < 3)
            fail("face_too_small", "face " + std::to_string(k) + " (" + src.where() + ") has " +
                                       std::to_string(count) +
                                       " vertices; a face needs at least 3");
          face_begin = mesh.corner_vertex.size();
          for (std::uint64_t j = 0; j < count; ++j) {
            long long v = 0;
            if (!read_integer(src, p.type, v)) truncated(k);
            if (v < 0 || static_cast<std::uint64_t>(v) >= nv)
              fail("index_out_of_range", "face " + std::to_string(k) + " (" + src.where() +
                                             ") references vertex " + std::to_string(v) +
                                             ", the file has " + std::to_string(nv) + " vertices");
            mesh.corner_vertex.push_back(static_cast<Index>(v));
          }
        } else if (p.role == Role::FaceTexcoord) {
          tc.clear();
          for (std::uint64_t j = 0; j < count; ++j) {
            double value = 0;
            if (!src.scalar(p.type, value)) truncated(k);
            tc.push_back(value);
          }
          has_tc = true;
        } else {
          if (!src.skip(p.type, count)) truncated(k);
        }
      }
      if (is_vertex) {
        const Vec3 pos{xyz[0], xyz[1], xyz[2]};
        if (!is_finite(pos))
          fail("non_finite", "vertex " + std::to_string(k) + " (" + src.where() +
                                 ") has a non-finite coordinate");
        mesh.positions.push_back(pos);
        if (vertex_uv) {
          if (!std::isfinite(uv[0]) || !std::isfinite(uv[1]))
            fail("non_finite", "vertex " + std::to_string(k) + " (" + src.where() +
                                   ") has a non-finite texture coordinate");
          vertex_uvs.push_back({uv[0], uv[1]});
        }
      } else if (is_face) {
        mesh.face_start.push_back(static_cast<Index>(mesh.corner_vertex.size()));
        const std::size_t corners = mesh.corner_vertex.size() - face_begin;
        if (has_tc && tc.size() == 2 * corners) {
          bool finite = true;
          for (double d : tc) finite = finite && std::isfinite(d);
          if (finite) {
            for (std::size_t j = 0; j < corners; ++j)
              corner_uvs.push_back({tc[2 * j], tc[2 * j + 1]});
            ++faces_with_texcoord;
          }
        }
      }
    }
  }

  if (vertex_uv) {
    mesh.uvs = std::move(vertex_uvs);
    mesh.corner_uv = mesh.corner_vertex;
  } else if (face_has_texcoord_prop) {
    if (faces_with_texcoord == mesh.num_faces() && mesh.num_faces() > 0) {
      mesh.uvs = std::move(corner_uvs);
      mesh.corner_uv.resize(mesh.uvs.size());
      for (std::size_t c = 0; c < mesh.corner_uv.size(); ++c)
        mesh.corner_uv[c] = static_cast<Index>(c);
    } else if (mesh.num_faces() > 0) {
      result.warnings.push_back("only " + std::to_string(faces_with_texcoord) + " of " +
                                std::to_string(mesh.num_faces()) +
                                " faces have a valid 'texcoord' list; texture coordinates were "
                                "dropped");
    }
  }
  if (src.trailing() > 0)
    result.warnings.push_back("ignored " + std::to_string(src.trailing()) +
                              " bytes after the last PLY element");
}

}  // namespace

ReadResult read_ply(std::string_view bytes, const ReadOptions& options) {
  ReadResult result;
  Header h = parse_header(bytes);
  int vertex_el, face_el;
  bool vertex_uv;
  assign_roles(h, vertex_el, face_el, vertex_uv);

  // Counts against the limit and against the bytes present, before reading
  // (and so before allocating) anything.
  const bool binary = h.encoding != Encoding::Ascii;
  std::uint64_t remaining = bytes.size() - h.data_start;
  if (!binary) remaining += 1;  // the last value needs no separator
  for (const Element& e : h.elements) {
    if (e.count > options.max_elements)
      fail("too_large", at_line(e.line) + ": the PLY header declares " + std::to_string(e.count) +
                            " '" + e.name + "' elements, more than the limit of " +
                            std::to_string(options.max_elements));
    // Smallest size of one element: binary, the scalars and the list counts;
    // ascii, one character and one separator per value.
    std::uint64_t min_size = 0;
    for (const Property& p : e.props)
      min_size += binary ? type_size(p.is_list ? p.count_type : p.type) : 2;
    if (min_size == 0) continue;
    if (e.count > remaining / min_size) {
      const std::string msg = at_line(e.line) + ": the PLY header declares " +
                              std::to_string(e.count) + " '" + e.name +
                              "' elements, which need at least " + std::to_string(e.count) + " x " +
                              std::to_string(min_size) + " bytes, but only " +
                              std::to_string(bytes.size() - h.data_start) + " bytes of data remain";
      fail(binary ? "truncated" : "too_large", msg);
    }
    remaining -= e.count * min_size;
  }

  switch (h.encoding) {
    case Encoding::Ascii: {
      AsciiSource src(bytes, h.data_start, h.data_line);
      read_body(src, h, vertex_el, vertex_uv, result);
      break;
    }
    case Encoding::BinaryLE:
    case Encoding::BinaryBE: {
      const bool big_endian_host = std::endian::native == std::endian::big;
      const bool swap = (h.encoding == Encoding::BinaryBE) != big_endian_host;
      BinarySource src(bytes, h.data_start, swap);
      read_body(src, h, vertex_el, vertex_uv, result);
      break;
    }
  }
  (void)face_el;
  return result;
}

// ---- writer -------------------------------------------------------------------

namespace {

template <class T>
void put(std::string& out, T value) {
  char b[sizeof(T)];
  std::memcpy(b, &value, sizeof(T));
  if constexpr (std::endian::native == std::endian::big)
    for (std::size_t i = 0; i < sizeof(T) / 2; ++i) std::swap(b[i], b[sizeof(T) - 1 - i]);
  out.append(b, sizeof(T));
}

}  // namespace

std::string write_ply(const PolyMesh& mesh, const WriteOptions& options) {
  const bool binary = options.binary;
  const std::size_t nv = mesh.num_vertices(), nf = mesh.num_faces();

  // Per-vertex uvs when every vertex has a single uv value; otherwise per corner.
  bool vertex_uv = false, corner_uv = false;
  std::vector<Vec2> per_vertex;
  if (mesh.has_uvs()) {
    per_vertex.assign(nv, Vec2{});
    std::vector<char> seen(nv, 0);
    vertex_uv = true;
    for (std::size_t c = 0; c < mesh.num_corners() && vertex_uv; ++c) {
      const Index v = mesh.corner_vertex[c];
      const Vec2 t = mesh.uvs[mesh.corner_uv[c]];
      if (!seen[v]) {
        seen[v] = 1;
        per_vertex[v] = t;
      } else if (!(per_vertex[v] == t)) {
        vertex_uv = false;
      }
    }
    corner_uv = !vertex_uv;
  }
  std::size_t max_face = 0;
  for (std::size_t f = 0; f < nf; ++f)
    max_face = std::max<std::size_t>(max_face, mesh.face_size(f));
  const bool uchar_count = max_face <= 255;

  std::string out;
  out += "ply\nformat ";
  out += binary ? "binary_little_endian 1.0\n" : "ascii 1.0\n";
  out += "comment qmap\nelement vertex " + std::to_string(nv) + "\n";
  out += "property double x\nproperty double y\nproperty double z\n";
  if (vertex_uv) out += "property double u\nproperty double v\n";
  out += "element face " + std::to_string(nf) + "\n";
  // Indices as int (what most readers expect), uint only past 2^31 vertices.
  const bool int_index = nv <= 0x7fffffffu;
  out += std::string("property list ") + (uchar_count ? "uchar " : "int ") +
         (int_index ? "int" : "uint") + " vertex_indices\n";
  if (corner_uv)
    out += uchar_count ? "property list uchar double texcoord\n"
                       : "property list int double texcoord\n";
  out += "end_header\n";

  if (binary) {
    out.reserve(out.size() + nv * 40 + nf * 2 + mesh.num_corners() * (corner_uv ? 12 : 4));
    for (std::size_t v = 0; v < nv; ++v) {
      const Vec3& p = mesh.positions[v];
      put(out, p.x);
      put(out, p.y);
      put(out, p.z);
      if (vertex_uv) {
        put(out, per_vertex[v].u);
        put(out, per_vertex[v].v);
      }
    }
    for (std::size_t f = 0; f < nf; ++f) {
      const Index n = mesh.face_size(f);
      if (uchar_count)
        put(out, static_cast<std::uint8_t>(n));
      else
        put(out, static_cast<std::int32_t>(n));
      // int and uint have the same bytes for indices below 2^31.
      for (Index c = mesh.face_start[f]; c < mesh.face_start[f + 1]; ++c)
        put(out, static_cast<std::uint32_t>(mesh.corner_vertex[c]));
      if (corner_uv) {
        if (uchar_count)
          put(out, static_cast<std::uint8_t>(2 * n));
        else
          put(out, static_cast<std::int32_t>(2 * n));
        for (Index c = mesh.face_start[f]; c < mesh.face_start[f + 1]; ++c) {
          const Vec2 t = mesh.uvs[mesh.corner_uv[c]];
          put(out, t.u);
          put(out, t.v);
        }
      }
    }
  } else {
    for (std::size_t v = 0; v < nv; ++v) {
      const Vec3& p = mesh.positions[v];
      append_number(out, p.x);
      out += ' ';
      append_number(out, p.y);
      out += ' ';
      append_number(out, p.z);
      if (vertex_uv) {
        out += ' ';
        append_number(out, per_vertex[v].u);
        out += ' ';
        append_number(out, per_vertex[v].v);
      }
      out += '\n';
    }
    for (std::size_t f = 0; f < nf; ++f) {
      const Index n = mesh.face_size(f);
      append_number(out, n);
      for (Index c = mesh.face_start[f]; c < mesh.face_start[f + 1]; ++c) {
        out += ' ';
        append_number(out, mesh.corner_vertex[c]);
      }
      if (corner_uv) {
        out += ' ';
        append_number(out, 2 * n);
        for (Index c = mesh.face_start[f]; c < mesh.face_start[f + 1]; ++c) {
          const Vec2 t = mesh.uvs[mesh.corner_uv[c]];
          out += ' ';
          append_number(out, t.u);
          out += ' ';
          append_number(out, t.v);
        }
      }
      out += '\n';
    }
  }
  return out;
}

}  // namespace qmap::io
