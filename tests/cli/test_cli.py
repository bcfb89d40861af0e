"""End-to-end tests of the `qmap` command line: exit codes, one-line errors,
JSON outputs checked against the schemas in proto/.

Run by ctest with QMAP_CLI (path of the binary), QMAP_TEST_DATA_DIR and
QMAP_PROTO_DIR in the environment. Uses Debian's python3-jsonschema."""
import json
import math
import os
import subprocess
import tempfile
import unittest

import jsonschema

QMAP = os.environ["QMAP_CLI"]
DATA = os.environ["QMAP_TEST_DATA_DIR"]
PROTO = os.environ["QMAP_PROTO_DIR"]



def moebius_obj(n=8):
    """A Moebius strip of n quads: no repair makes it orientable."""
    lines = []
    for i in range(n):
        t = 2 * math.pi * i / n
        c = (math.cos(t), math.sin(t), 0.0)
        w = (0.3 * math.cos(t / 2) * math.cos(t), 0.3 * math.cos(t / 2) * math.sin(t),
             0.3 * math.sin(t / 2))
        lines.append("v %.6f %.6f %.6f" % tuple(c[k] - w[k] for k in range(3)))
        lines.append("v %.6f %.6f %.6f" % tuple(c[k] + w[k] for k in range(3)))
    for i in range(n - 1):
        lines.append("f %d %d %d %d" % (2 * i + 1, 2 * i + 3, 2 * i + 4, 2 * i + 2))
    lines.append("f %d 2 1 %d" % (2 * n - 1, 2 * n))  # the half twist
    return "\n".join(lines) + "\n"

def run(*args):
    return subprocess.run([QMAP, *args], capture_output=True, text=True, timeout=120)


def read_obj(path):
    """Vertices and faces (vertex indices, 0-based) of an OBJ file."""
    verts, faces = [], []
    with open(path) as f:
        for line in f:
            t = line.split()
            if not t:
                continue
            if t[0] == "v":
                verts.append(tuple(float(x) for x in t[1:4]))
            elif t[0] == "f":
                faces.append([int(x.split("/")[0]) - 1 for x in t[1:]])
    return verts, faces


def schema(name):
    with open(os.path.join(PROTO, name)) as f:
        return json.load(f)


class CliTest(unittest.TestCase):
    def setUp(self):
        self.tmp = tempfile.TemporaryDirectory()
        self.addCleanup(self.tmp.cleanup)

    def path(self, name):
        return os.path.join(self.tmp.name, name)

    def test_usage_errors_exit_2(self):
        for args in [(), ("frobnicate",), ("info",), ("split", "x.obj"),
                     ("split", "x.obj", "-o", "out.xyz"), ("info", "a", "--bogus"),
                     ("metrics", "a.obj", "b.obj", "--samples", "many")]:
            r = run(*args)
            self.assertEqual(r.returncode, 2, (args, r.stderr))
            self.assertIn("qmap", r.stderr)

    def test_map_carry_down_option(self):
        model = os.path.join(DATA, "decimated-knight.off")
        r = run("map", model, "-o", self.path("m.obj"), "--carry-down", "sometimes")
        self.assertEqual(r.returncode, 2, r.stderr)
        self.assertIn("--carry-down takes fallback, first or never, got 'sometimes'", r.stderr)

    def test_invalid_input_exit_3_with_one_clear_line(self):
        empty = self.path("empty.obj")
        open(empty, "w").close()
        bad_index = self.path("bad.obj")
        with open(bad_index, "w") as f:
            f.write("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 7\n")
        cases = {
            os.path.join(self.tmp.name, "missing.obj"): "io_error",
            empty: "empty_file",
            bad_index: "index_out_of_range",
        }
        for path, code in cases.items():
            r = run("info", path)
            self.assertEqual(r.returncode, 3, r.stderr)
            lines = [l for l in r.stderr.splitlines() if l.strip()]
            self.assertEqual(len(lines), 1, r.stderr)
            self.assertIn(code, lines[0])
        r = run("info", bad_index)
        self.assertIn("line 4", r.stderr)

    def test_unwritable_output_exit_1(self):
        r = run("split", os.path.join(DATA, "decimated-knight.off"), "-o",
                os.path.join(self.tmp.name, "no", "such", "dir", "x.obj"))
        self.assertEqual(r.returncode, 1, r.stderr)
        self.assertIn("write_error", r.stderr)

    def test_non_manifold_edge_is_cut_apart(self):
        # A fin standing on a sheet of two triangles: cut loose along the edge.
        p = self.path("fin.obj")
        with open(p, "w") as f:
            f.write("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 -1 0\nv 0 0 1\nf 1 2 3\nf 2 1 4\nf 1 2 5\n")
        r = run("info", p)
        self.assertEqual(r.returncode, 0, r.stderr)
        self.assertIn("1 non-manifold edges cut apart", r.stdout)
        r = run("info", p, "--json")
        report = json.loads(r.stdout)
        jsonschema.validate(report, schema("mesh_report.schema.json"))
        self.assertEqual(report["repairs"]["cut_edges"], 1)
        self.assertEqual(report["components"], 2)
        self.assertTrue(report["manifold"])

    def test_non_orientable_is_refused(self):
        p = self.path("moebius.obj")
        with open(p, "w") as f:
            f.write(moebius_obj())
        r = run("info", p)
        self.assertEqual(r.returncode, 3)
        self.assertIn("non_orientable", r.stderr)

    def test_info_json_matches_schema_and_counts(self):
        r = run("info", os.path.join(DATA, "cow.obj"), "--json")
        self.assertEqual(r.returncode, 0, r.stderr)
        report = json.loads(r.stdout)
        jsonschema.validate(report, schema("mesh_report.schema.json"))
        self.assertEqual(report["format"], "obj")
        self.assertEqual(report["genus"], 0)
        self.assertEqual(report["components"], 1)
        self.assertGreaterEqual(report["repairs"]["split_vertices"], 1)
        self.assertTrue(report["manifold"])

    def test_info_text(self):
        r = run("info", os.path.join(DATA, "fertility.off"))
        self.assertEqual(r.returncode, 0, r.stderr)
        self.assertIn("genus                4", r.stdout)

    def test_split_convert_metrics(self):
        model = os.path.join(DATA, "decimated-knight.off")
        split = self.path("knight-split.obj")
        r = run("split", model, "-o", split)
        self.assertEqual(r.returncode, 0, r.stderr)
        drc = self.path("knight-split.drc")
        r = run("convert", split, "-o", drc)
        self.assertEqual(r.returncode, 0, r.stderr)
        r = run("info", drc, "--json")
        self.assertEqual(r.returncode, 0, r.stderr)
        info = json.loads(r.stdout)
        self.assertEqual(info["faces_by_size"], {"4": 3000})
        self.assertEqual(info["format"], "drc")
        out = self.path("m.json")
        r = run("metrics", model, drc, "-o", out)
        self.assertEqual(r.returncode, 0, r.stderr)
        with open(out) as f:
            m = json.load(f)
        jsonschema.validate(m, schema("metrics.schema.json"))
        self.assertTrue(m["quad_only"])
        self.assertEqual(m["faces"], 3000)
        self.assertEqual(m["genus"], {"original": 0, "remesh": 0})
        # The split lies on the input surface: only float32 rounding of Draco.
        self.assertLess(m["hausdorff_over_diag"], 1e-6)
        self.assertGreater(m["scaled_jacobian"]["min"], 0)

    def test_simplify(self):
        model = os.path.join(DATA, "decimated-knight.off")
        base = self.path("base.obj")
        kf = self.path("kf")
        r = run("simplify", model, "-o", base, "--keyframes-dir", kf)
        self.assertEqual(r.returncode, 0, r.stderr)
        summary = json.loads(r.stdout)
        self.assertEqual(summary["input_quads"], 3000)
        self.assertLess(summary["base_quads"], 300)
        self.assertEqual(summary["keyframes"]["count"], len(os.listdir(kf)))
        self.assertEqual(summary["keyframes"]["quads"][0], 3000)
        self.assertEqual(summary["keyframes"]["quads"][-1], summary["base_quads"])
        r = run("info", base, "--json")
        info = json.loads(r.stdout)
        self.assertEqual(info["faces_by_size"], {"4": summary["base_quads"]})
        self.assertEqual(info["genus"], 0)
        r = run("simplify", model, "-o", base, "--base-quads", "2000")
        self.assertEqual(r.returncode, 0, r.stderr)
        summary = json.loads(r.stdout)
        self.assertTrue(summary["target_reached"])
        self.assertLessEqual(summary["base_quads"], 2000)
        self.assertEqual(summary["requested"], {"base_quads": 2000})

    def test_simplify_unreachable_target(self):
        # Six quads for a genus-3 model: not an error; both numbers reported.
        model = os.path.join(DATA, "3holes.off")
        r = run("simplify", model, "-o", self.path("b.obj"), "--base-quads", "6")
        self.assertEqual(r.returncode, 0, r.stderr)
        summary = json.loads(r.stdout)
        self.assertFalse(summary["target_reached"])
        self.assertEqual(summary["requested"], {"base_quads": 6})
        self.assertGreater(summary["base_quads"], 6)
        self.assertIn("stopped before the target", summary["stop_reason"])

    def test_simplify_progress(self):
        model = os.path.join(DATA, "decimated-knight.off")
        r = run("simplify", model, "-o", self.path("b.obj"), "--progress")
        self.assertEqual(r.returncode, 0, r.stderr)
        self.assertRegex(r.stderr, r"simplify +\[")
        self.assertIn("100%", r.stderr)
        json.loads(r.stdout)  # the summary stays clean JSON on stdout
        r = run("simplify", model, "-o", self.path("b.obj"))
        self.assertNotRegex(r.stderr, r"simplify +\[")  # not a terminal: no bar

    def test_simplify_bad_options(self):
        model = os.path.join(DATA, "decimated-knight.off")
        base = self.path("base.obj")
        for args, needle in [(("--base-quads", "abc"), "--base-quads"),
                             (("--base-quads", "5", "--max-extraordinary", "5"), "not both"),
                             (("--feature-angle", "200"), "feature_angle"),
                             (("--keyframe-distance", "-1"), "keyframe_distance")]:
            r = run("simplify", model, "-o", base, *args)
            self.assertEqual(r.returncode, 2, (args, r.stderr))
            self.assertIn(needle, r.stderr)

    def test_remesh_cad_style_input(self):
        # A 48-facet STL-style cylinder (one row of long facets, fan caps):
        # its long edges are split before the quad split, and the metrics
        # say so (input_refinement); the grid comes out sound.
        import math
        cyl = self.path("cyl.obj")
        n, h = 48, 3.0
        with open(cyl, "w") as f:
            for z in (0.0, h):
                for i in range(n):
                    a = 2 * math.pi * i / n
                    f.write("v %.9g %.9g %.9g\n" % (math.cos(a), math.sin(a), z))
            f.write("v 0 0 0\nv 0 0 %g\n" % h)
            for i in range(n):
                a, b, c, d = i + 1, (i + 1) % n + 1, n + (i + 1) % n + 1, n + i + 1
                f.write("f %d %d %d\nf %d %d %d\n" % (a, b, c, a, c, d))
                f.write("f %d %d %d\nf %d %d %d\n" % (2 * n + 1, b, a, 2 * n + 2, d, c))
        metrics = self.path("cyl.json")
        r = run("remesh", cyl, "-o", self.path("cyl_r.obj"), "--metrics", metrics,
                "--target-vertices", "2000")
        self.assertEqual(r.returncode, 0, r.stderr)
        with open(metrics) as f:
            m = json.load(f)
        jsonschema.validate(m, schema("metrics.schema.json"))
        self.assertGreater(m["input_refinement"]["thin_area_fraction"], 0.9)
        self.assertGreater(m["input_refinement"]["split_edges"], 0)
        self.assertEqual(m["base_domain"]["retries"], 0)
        self.assertEqual(m["base_domain"]["tolerance"], 0.1)
        self.assertEqual(m["scaled_jacobian"]["inverted"], 0)
        self.assertGreater(m["scaled_jacobian"]["median"], 0.9)

    def test_remesh(self):
        model = os.path.join(DATA, "decimated-knight.off")
        out, base, metrics = self.path("r.obj"), self.path("b.obj"), self.path("m.json")
        r = run("remesh", model, "-o", out, "--base", base, "--metrics", metrics,
                "--target-vertices", "2000")
        self.assertEqual(r.returncode, 0, r.stderr)
        with open(metrics) as f:
            m = json.load(f)
        jsonschema.validate(m, schema("metrics.schema.json"))
        self.assertTrue(m["quad_only"])
        self.assertEqual(m["genus"], {"original": 0, "remesh": 0})
        self.assertEqual(m["uv"]["flipped_faces"], 0)
        self.assertEqual(m["uv"]["overlapping_faces"], 0)
        self.assertEqual(m["uv"]["charts"], m["base_domain"]["quads"])
        # Texels about square: each face's UV aspect over its aspect on the
        # surface, recomputed from the OBJ written, as reported.
        verts, texs, ratios = [], [], []
        with open(out) as f:
            for line in f:
                p = line.split()
                if not p:
                    continue
                if p[0] == "v":
                    verts.append([float(x) for x in p[1:4]])
                elif p[0] == "vt":
                    texs.append([float(x) for x in p[1:3]])
                elif p[0] == "f":
                    c = [(int(x.split("/")[0]) - 1, int(x.split("/")[1]) - 1) for x in p[1:]]
                    P = [verts[i] for i, _ in c]
                    T = [texs[j] for _, j in c]
                    su = math.dist(P[1], P[0]) + math.dist(P[2], P[3])
                    sv = math.dist(P[2], P[1]) + math.dist(P[3], P[0])
                    tu = math.dist(T[1], T[0]) + math.dist(T[2], T[3])
                    tv = math.dist(T[2], T[1]) + math.dist(T[3], T[0])
                    a = (tu / tv) / (su / sv)
                    ratios.append(max(a, 1 / a))
        ratios.sort()
        median = ratios[int(0.5 * (len(ratios) - 1) + 0.5)]
        self.assertAlmostEqual(m["uv"]["texel_anisotropy"]["median"], median, delta=1e-3)
        self.assertLess(m["uv"]["texel_anisotropy"]["median"], 1.3)
        self.assertLess(m["uv"]["texel_anisotropy"]["p95"], 2.5)
        # Every extraordinary vertex of R^0 is a base-domain vertex.
        self.assertEqual(m["extraordinary_vertices"]["total"],
                         m["base_domain"]["extraordinary_vertices"])
        self.assertEqual(m["options"]["target_vertices"], 2000)
        # Default stopping rule: the base domain stays within base_tolerance.
        self.assertIn("deviates from the input", m["base_domain"]["stop_reason"])
        self.assertLess(m["hausdorff_over_diag"], 0.06)
        self.assertLess(m["scaled_jacobian"]["inverted"], 0.01 * m["faces"])
        self.assertGreater(m["scaled_jacobian"]["median"], 0.8)
        self.assertGreater(m["stage_seconds"]["total"], 0)
        # Inverted quads left over make the result approximate, and say so.
        inverted = m["scaled_jacobian"]["inverted"]
        self.assertEqual(m["approximate"], inverted > 0)
        self.assertEqual(any("are inverted" in w for w in m["warnings"]), inverted > 0)
        # Crushed quads (a side under 2% of the median) are counted and said.
        crushed = m["edge_length"]["crushed_faces"]
        self.assertEqual(any("are crushed" in w for w in m["warnings"]), crushed > 0)
        # A remesh farther than 1% of d_B says so, with the side and where.
        far = m["hausdorff_over_diag"] > 0.01
        self.assertEqual(any("at its farthest" in w for w in m["warnings"]), far)
        sides = m["hausdorff_sides"]
        self.assertAlmostEqual(max(sides["original_to_remesh"]["over_diag"],
                                   sides["remesh_to_original"]["over_diag"]),
                               m["hausdorff_over_diag"])
        self.assertGreater(m["edge_length"]["median"], 0)
        self.assertLessEqual(m["edge_length"]["min"], m["edge_length"]["median"])
        with open(out) as f:
            lines = f.read().splitlines()
        faces = [l for l in lines if l.startswith("f ")]
        self.assertEqual(len(faces), m["faces"])
        self.assertTrue(all(len(l.split()) == 5 and "/" in l for l in faces))
        self.assertTrue(any(l.startswith("vt ") for l in lines))
        r = run("info", base, "--json")
        self.assertEqual(json.loads(r.stdout)["faces_by_size"], {"4": m["base_domain"]["quads"]})

    def test_map_bijective(self):
        # Spot at default options: the layout holds, so the map is fold-free
        # by construction (checked triangle by triangle) and exit code 0.
        out = self.path("spot_mapped.obj")
        r = run("map", os.path.join(DATA, "spot.obj"), "-o", out)
        self.assertEqual(r.returncode, 0, r.stderr)
        j = json.loads(r.stdout)
        lay = j["map"]["layout"]
        self.assertTrue(lay["bijective"])
        self.assertEqual(lay["failure"], "")
        self.assertEqual(lay["regions"], j["base_quads"])
        self.assertEqual(lay["flipped"], 0)
        self.assertEqual(lay["degenerate"], 0)
        self.assertEqual(j["map"]["folded_triangles"], 0)
        self.assertTrue(j["map"]["bijective"])
        self.assertGreater(j["map"]["tracked_folded_after_relaxation"], 0)
        self.assertEqual(j["nodes"], j["input_quads"] + len(read_obj(out)[0]) + lay["nodes_added"])
        self.assertFalse(any("no fold-free map" in w for w in j["warnings"]))
        # The tracked map level by level, coarser and coarser (each at most
        # half the quads of the one before), down to the base domain, whose
        # count is the one before the relaxation.
        levels = j["map"]["levels"]
        self.assertGreaterEqual(len(levels), 3)
        quads = [l["quads"] for l in levels]
        self.assertLessEqual(quads[0] * 2, j["input_quads"])
        for a, b in zip(quads[:-1], quads[1:-1]):
            self.assertLessEqual(2 * b, a + 1)
        self.assertLess(quads[-1], quads[-2])
        self.assertEqual(quads[-1], j["base_quads"])
        self.assertEqual(levels[-1]["extraordinary"], j["base_extraordinary"])
        self.assertEqual(levels[-1]["folded_triangles"],
                         j["map"]["tracked_folded_before_relaxation"])
        self.assertEqual(j["map"]["worst_level_folds"],
                         max(l["folded_triangles"] for l in levels))

    def test_map_debug_view(self):
        model = os.path.join(DATA, "decimated-knight.off")
        out, base = self.path("mapped.obj"), self.path("base.obj")
        # About 100 base quads, one of issue 4's sizes. With the routing
        # guided at weight 50 alone no layout is found on this coarse,
        # creased model (its paths still share nodes), so the tracked map is
        # kept with its folded sub-triangles: exit code 4 with the outputs
        # written, 0 with --allow-folds. (At the default weights, 50 then 5,
        # the layout holds: below. The layout carried down from a finer
        # level, tried last by default, is turned off here: it would hold,
        # after replaying 975 of the simplifier's steps.)
        strong = ("--guide-weights", "50", "--carry-down", "never")
        r = run("map", model, "-o", out, "--base", base, "--base-quads", "100", *strong)
        self.assertEqual(r.returncode, 4, r.stderr)
        self.assertIn("mapping_failed: no fold-free layout (", r.stderr)
        j = json.loads(r.stdout)
        lay = j["map"]["layout"]
        self.assertFalse(lay["bijective"])
        self.assertIn(lay["failure"], r.stderr)
        self.assertEqual(lay["nodes_added"], 0)
        self.assertGreater(j["map"]["folded_triangles"], 0)
        self.assertEqual(j["map"]["folded_triangles"],
                         j["map"]["tracked_folded_after_relaxation"])
        self.assertIn(str(j["map"]["folded_triangles"]) + " of 12000 sub-triangles", r.stderr)
        self.assertFalse(j["map"]["bijective"])
        self.assertLessEqual(j["base_quads"], 100)
        self.assertEqual(j["input_quads"], 3000)
        self.assertEqual(j["nodes"], 3002 + 3000)
        self.assertEqual(j["unmapped_vertices"], 0)
        self.assertEqual(j["triangles"], 4 * 3000)
        self.assertLess(j["map"]["folded_triangles"],
                        j["map"]["tracked_folded_before_relaxation"])
        # M itself, every vertex on the base domain: as many vertices and
        # faces as the quad split, each vertex within the base's box.
        mapped = read_obj(out)
        self.assertEqual(len(mapped[0]), 3002)
        self.assertEqual(len(mapped[1]), 3000)
        bv, _ = read_obj(base)
        for axis in range(3):
            lo, hi = min(p[axis] for p in bv), max(p[axis] for p in bv)
            pad = 1e-9 * (hi - lo + 1)
            self.assertTrue(all(lo - pad <= p[axis] <= hi + pad for p in mapped[0]))
        r = run("info", base, "--json")
        self.assertEqual(json.loads(r.stdout)["faces_by_size"], {"4": j["base_quads"]})
        # The remesh's base domain at the same options is this one (its map
        # is the tracked one over M's vertices alone, folds counted over
        # each quad's two halves: a count of its own).
        rb = self.path("rbase.obj")
        r = run("remesh", model, "-o", self.path("r.obj"), "--base", rb, "--base-quads", "100",
                "--target-vertices", "500", "--metrics", self.path("m.json"))
        self.assertEqual(r.returncode, 0, r.stderr)
        with open(rb) as f1, open(base) as f2:
            self.assertEqual(f1.read(), f2.read())
        with open(self.path("m.json")) as f:
            m = json.load(f)
        self.assertLess(m["map"]["folded_triangles"],
                        m["map"]["folded_triangles_before_relaxation"])
        r = run("map", model, "-o", out, "--base-quads", "100", "--allow-folds", *strong)
        self.assertEqual(r.returncode, 0, r.stderr)
        self.assertEqual(json.loads(r.stdout)["map"], j["map"])  # deterministic
        # The default weights: the routing starts again at 5 and holds.
        r = run("map", model, "-o", out, "--base-quads", "100")
        self.assertEqual(r.returncode, 0, r.stderr)
        lay = json.loads(r.stdout)["map"]["layout"]
        self.assertTrue(lay["bijective"])
        self.assertEqual(lay["guide_weight"], 5)
        self.assertEqual(lay["regions"], json.loads(r.stdout)["base_quads"])
        for bad in ("50,x", "-1", ""):
            r = run("map", model, "-o", out, "--guide-weights", bad)
            self.assertEqual(r.returncode, 2, bad)
            self.assertIn("--guide-weights", r.stderr)
        r = run("map", model, "-o", out, "--base-quads", "5", "--max-extraordinary", "5")
        self.assertEqual(r.returncode, 2)
        self.assertIn("exclude", r.stderr)

    def test_remesh_extraordinary_goal(self):
        # The knight first deviates with more than 100 extraordinary vertices:
        # with the goal its domain simplifies on where it does not deviate,
        # and the metrics say how many quads were kept where it did.
        model = os.path.join(DATA, "decimated-knight.off")
        runs = {}
        for name, args in (("plain", ()), ("goal", ("--extraordinary-goal", "100"))):
            out, metrics = self.path(name + ".obj"), self.path(name + ".json")
            r = run("remesh", model, "-o", out, "--metrics", metrics, "--target-vertices", "2000",
                    *args)
            self.assertEqual(r.returncode, 0, r.stderr)
            with open(metrics) as f:
                runs[name] = json.load(f)
        plain, goal = runs["plain"], runs["goal"]
        jsonschema.validate(goal, schema("metrics.schema.json"))
        self.assertIsNone(plain["options"]["extraordinary_goal"])
        self.assertEqual(goal["options"]["extraordinary_goal"], 100)
        self.assertEqual(plain["base_domain"]["kept_deviating"], 0)
        self.assertGreater(goal["base_domain"]["kept_deviating"], 0)
        self.assertIn("in places", goal["base_domain"]["stop_reason"])
        self.assertLess(goal["base_domain"]["extraordinary_vertices"],
                        plain["base_domain"]["extraordinary_vertices"])
        self.assertEqual(goal["extraordinary_vertices"]["total"],
                         goal["base_domain"]["extraordinary_vertices"])

    def test_remesh_bad_options(self):
        model = os.path.join(DATA, "decimated-knight.off")
        for args, needle in [(("--level", "x"), "level"),
                             (("--target-vertices", "3"), "target_vertices"),
                             (("--base-quads", "5", "--max-extraordinary", "5"), "exclude"),
                             (("--target-vertices", "500", "--level", "2"), "not both"),
                             (("--extraordinary-goal", "-2"), "extraordinary_goal"),
                             (("--extraordinary-goal", "many"), "extraordinary_goal")]:
            r = run("remesh", model, "-o", self.path("r.obj"), *args)
            self.assertEqual(r.returncode, 2, (args, r.stderr))
            self.assertIn(needle, r.stderr)


if __name__ == "__main__":
    unittest.main(verbosity=2)
