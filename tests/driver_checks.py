"""Checks of the engine drivers' pure parts, run by tests/test_drivers.py under Debian's /usr/bin/python3
(the interpreter the engines use) WITHOUT the engines: numpy and the standard library only, no pytest.

    /usr/bin/python3 tests/driver_checks.py ENGINE INPUTS_DIR CHECK

INPUTS_DIR is a run's inputs/ folder written by the adapter's write_inputs (the driver, law.py,
driver_files.py, params.json and the data files); CHECK names one function below. Exit 0 when it holds.
"""

import csv
import json
import math
import os
import sys
import tempfile


def load_driver(inputs):
    sys.path.insert(0, inputs)
    import crush  # the driver as copied into inputs/

    assert os.path.dirname(os.path.abspath(crush.__file__)) == os.path.abspath(inputs)
    return crush


def close(a, b, rel=1e-15):
    return abs(a - b) <= rel * max(abs(a), abs(b))


# ----------------------------------------------------------------------------- yade (tests/test_drivers.py scenario)
# Spheres r = 0.002 and 0.0015, one bond, k_r = 700, k_w = 1300, break_compression "none", 7 steps, every 3.


def yade_imports_without_yade(crush):
    assert "yade" not in sys.modules and "esys" not in sys.modules
    assert callable(crush.main)


def yade_reads_params_and_specimen(crush, inputs):
    params, spheres, bonds, path = crush.read_inputs(inputs)
    assert params["dt"] == 0.001 and params["steps"] == 7 and params["every"] == 3
    assert params["break_compression"] == math.inf, "null in params.json is a break that never happens"
    assert params["break_tension"] == 1e-3
    assert [s["radius"] for s in spheres] == [0.002, 0.0015]
    assert spheres[1]["position"] == (0.0035, 0.0, 0.0) and spheres[1]["velocity"] is None
    assert bonds == [(0, 1, 0.0035)]
    assert len(path) == params["steps"] + 2 and path[0][0] < path[0][1]
    with open(os.path.join(inputs, "params.json")) as f:
        raw = json.load(f)
    assert raw["break_compression"] is None


def yade_stiffness_tables_are_the_laws(crush, inputs):
    radius = [0.002, 0.0015, 0.001]
    repulsion, wall = crush.stiffness_tables(radius, 700.0, 1300.0)
    for k, r in enumerate(radius):
        assert close(repulsion[k], 700.0 * math.pi * r * r) and close(wall[k], 1300.0 * math.pi * r * r)
        assert type(repulsion[k]) is float
    # a pair takes the smaller sphere's value, bit for bit the law's k_r * pi * min(ri, rj)^2
    import law

    for i in range(3):
        for j in range(3):
            if i != j:
                want = float(700.0 * law.contact_area(radius[i], radius[j]))
                assert crush.pair_stiffness(i, j, 3, repulsion, wall) == want
    # ids from n_spheres on are platens: the sphere's wall stiffness, whichever side the platen is on
    assert crush.pair_stiffness(1, 3, 3, repulsion, wall) == wall[1]
    assert crush.pair_stiffness(4, 2, 3, repulsion, wall) == wall[2]
    assert crush.stiffness_tables([], 1.0, 1.0) == ([], [])


def yade_parameter_mapping(crush, inputs):
    sphere_k, platen_k = crush.joint_stiffnesses(1000.0, 1300.0)
    # JCFpm takes the mean of the two materials' values: spheres k, sphere-platen k_w
    assert sphere_k == 1000.0 and (sphere_k + platen_k) / 2.0 == 1300.0
    kn = 700.0 * math.pi * 0.0015**2
    fn_max, fs_max = crush.bond_strengths(kn, 1e-3, math.inf)
    assert close(fn_max / kn, 1e-3) and fs_max == math.inf
    params = crush.read_inputs(inputs)[0]
    assert params["contact_fix"] is True and params["platens"] is True
    assert params["platen_half_width"] == 50.0 * params["platen_half_thickness"]
    assert crush.TAN_COMPRESSION_BREAK == -1.0


def yade_break_kind_and_output_rules(crush, inputs):
    # the law's force is kn*(penetration - initD): negative means pulled apart
    assert crush.stretched_when_broken(-1e-4, 0.0) and not crush.stretched_when_broken(2e-5, 1e-5)
    assert [s for s in range(8) if crush.is_series_step(s, 3, 7)] == [0, 3, 6, 7]
    assert [s for s in range(5) if crush.is_series_step(s, 1, 4)] == [0, 1, 2, 3, 4]
    bonds = [(0, 1, 0.1), (1, 2, 0.1), (2, 3, 0.1)]
    assert crush.broken_bonds_per_particle(4, bonds, {0, 2}) == [1, 1, 1, 1]
    assert crush.broken_bonds_per_particle(4, bonds, {1}) == [0, 1, 1, 0]
    boxes = crush.platen_boxes((-0.01, 0.02), 5.0, 0.1, (0.5, -0.5))
    (bottom_centre, extents), (top_centre, _) = boxes
    assert extents == (5.0, 5.0, 0.1)
    assert bottom_centre[:2] == (0.5, -0.5) and close(bottom_centre[2] + 0.1, -0.01)
    assert close(top_centre[2] - 0.1, 0.02)


def yade_writers_keep_every_bit(crush, inputs):
    folder = tempfile.mkdtemp()
    rows = [(0, 0.0, 1e-300, -0.1, 0.1 + 0.2, 3, 0, 0, 1 / 3), (7, 0.007, 2.0, 3.0, 4.0, 2, 1, 0, 5e-324)]
    crush.write_series(folder, rows)
    with open(os.path.join(folder, "series.csv")) as f:
        table = list(csv.reader(f))
    assert table[0] == crush.SERIES_HEADER and len(table) == 3
    assert [float(x) for x in table[1]] == [float(x) for x in rows[0]]
    assert table[2][0] == "7" and table[2][5] == "2"
    assert not [n for n in os.listdir(folder) if n.endswith((".tmp", ".part"))]
    crush.write_snapshot(folder, 7, [(0.1, 0.2, 0.3)], [(1e-5, 0.0, -2.5)], [2])
    with open(os.path.join(folder, "snapshot_000007.csv")) as f:
        text = f.read()
    assert text == "x,y,z,vx,vy,vz,broken_bonds\n0.1,0.2,0.3,1e-05,0.0,-2.5,2\n", text


# ----------------------------------------------------------------------------- esys (tests/test_drivers.py scenario)
# The same two spheres and bond, break_tension 1e-3 and "none" in two runs, 7 steps, every 3, snapshot at 7.


def esys_imports_without_esys(crush):
    assert "esys" not in sys.modules and "yade" not in sys.modules
    assert callable(crush.main)


def esys_reads_params_classes_and_groups(crush, inputs):
    params, particles, bonds, path = crush.read_inputs(inputs)
    assert params["steps"] == 7 and params["every"] == 3 and params["output_steps"] == [0, 3, 6, 7]
    assert params["workers"] == 1 and params["snapshots"] == [7]
    assert len(params["classes"]) == 2, params["classes"]
    for c, cls in enumerate(params["classes"]):
        assert cls["tag"] == (1 << (c + 1)) - 1 and cls["at_least_mask"] == 1 << c
    (group,) = params["bond_groups"]
    assert group["tag"] == 0 and group["radius_class"] == 0
    assert [p["tag"] for p in particles] == [3, 1]  # the larger sphere is class 1, the smaller class 0
    assert bonds == [(0, 1, 0)]
    assert len(path) == 7 + 2


def esys_null_break_ratio_is_infinite(crush, inputs):
    params = crush.read_inputs(inputs)[0]
    with open(os.path.join(inputs, "params.json")) as f:
        raw = json.load(f)
    (group,) = params["bond_groups"]
    assert raw["bond_groups"][0]["break_ratio"] is None and group["break_ratio"] == math.inf


def esys_interaction_groups_from_params(crush, inputs):
    params = crush.read_inputs(inputs)[0]
    repulsion = crush.repulsion_groups(params)
    names = [prms["name"] for prms, _ in repulsion]
    # the sink for ESyS's after-break pair list must be the first group in name order
    assert names == ["broken_bond_pairs_sink", "repulsion_0", "repulsion_1"] and sorted(names) == names
    assert repulsion[0][1] == (0, -1, 0, -1)
    for c, (prms, tags) in enumerate(repulsion[1:]):
        cls = params["classes"][c]
        assert prms == {"name": "repulsion_%d" % c, "normalK": cls["repulsion_k"], "scaling": False}
        assert tags == (cls["tag"], cls["exact_mask"], cls["tag"], cls["at_least_mask"])
    (bond, excluded), = crush.bond_groups(params)
    group = params["bond_groups"][0]
    assert bond == {"name": "bond_0", "normalK": group["normal_k"], "breakDistance": math.inf, "tag": 0}
    assert excluded == "repulsion_0", "a bond keeps repulsion off its pair through its smaller sphere's class"
    walls = crush.wall_groups(params)
    assert [(w["name"], w["wallName"]) for w, _ in walls] == [
        ("bottom_wall_0", "bottom"), ("top_wall_0", "top"), ("bottom_wall_1", "bottom"), ("top_wall_1", "top")]
    assert walls[3] == ({"name": "top_wall_1", "wallName": "top", "normalK": params["classes"][1]["wall_k"]},
                        (params["classes"][1]["tag"], params["classes"][1]["exact_mask"]))
    no_sink = dict(params, sink_break_pairs=False)
    assert [prms["name"] for prms, _ in crush.repulsion_groups(no_sink)] == ["repulsion_0", "repulsion_1"]


def esys_saver_schedule(crush, inputs):
    assert crush.calls(7) == 9
    savers = crush.bond_count_savers(2, 7, 3, [7], raw="raw")
    sums = [s for s in savers if s["fileFormat"] == "SUM"]
    # per group: every 3 calls from call 2 (step 0's count) to the last call, and the last call alone
    assert [(s["interactionName"], s["beginTimeStep"], s["endTimeStep"], s["timeStepIncr"]) for s in sums] == [
        ("bond_0", 2, 9, 3), ("bond_0", 9, 9, 1), ("bond_1", 2, 9, 3), ("bond_1", 9, 9, 1)]
    raw = [s for s in savers if s["fileFormat"] == "RAW_WITH_ID"]
    assert [(s["fileName"], s["beginTimeStep"]) for s in raw] == [
        ("raw/bonds_intact_snapshot_000007_0.dat", 9), ("raw/bonds_intact_snapshot_000007_1.dat", 9)]
    # 6 = 2 x 3: no last-step saver is needed
    assert len(crush.bond_count_savers(1, 6, 3, [])) == 1
    energy = crush.kinetic_energy_savers(7, 3, raw="raw")
    assert [(s["fileName"], s["beginTimeStep"], s["endTimeStep"], s["timeStepIncr"]) for s in energy] == [
        ("raw/kinetic_energy.dat", 0, 7, 3), ("raw/kinetic_energy_last.dat", 7, 7, 1)]
    assert crush.stale_saver_files(["bonds_intact_0.dat", "kinetic_energy.dat", "platen_forces.csv", "x"]) == [
        "bonds_intact_0.dat", "kinetic_energy.dat"]


def esys_walls_follow_the_path_and_rebuild(crush, inputs):
    path = [(0.0, 1.0), (0.1, 0.9), (0.3, 0.7), (0.35, 0.65)]
    walls = crush.WallSchedule(path, 0.15)
    assert walls.moves(1) == (0.0, 0.0) and not walls.rebuild_due()
    # call m places the walls at step m-1's heights
    assert walls.moves(2) == (0.1, 0.9 - 1.0) and walls.wall_z == [0.1, 0.9] and not walls.rebuild_due()
    walls.moves(3)
    assert close(walls.wall_z[0], 0.3) and close(walls.wall_z[1], 0.7)
    assert walls.rebuild_due() and not walls.rebuild_due(), "a rebuild resets the travel"
    walls.moves(4)
    assert not walls.rebuild_due()


def esys_snapshot_rows_in_id_order(crush, inputs):
    rows = crush.snapshot_rows([(2, (1.0, 2.0, 3.0), (0.0, 0.0, 1.0)), (0, (0.5, 0.0, 0.0), (1e-9, 0.0, 0.0))])
    assert rows == [(0, 0.5, 0.0, 0.0, 1e-9, 0.0, 0.0), (2, 1.0, 2.0, 3.0, 0.0, 0.0, 1.0)]
    assert crush.SNAPSHOT_HEADER == ["id", "x", "y", "z", "vx", "vy", "vz"]


def esys_side_walls_and_grips_from_boundary(crush, inputs):
    boundary, grip_path = crush.read_boundary(inputs)
    assert boundary["side_walls"] == [] and boundary["grips"] is None and grip_path is None  # a platens run
    params = crush.read_inputs(inputs)[0]
    assert params["grips"] is None
    wall = {"name": "x_high", "axis": 0, "position_m": 0.008, "inward": -1}
    assert crush.side_wall_geometry(wall) == ((0.008, 0.0, 0.0), (-1.0, 0.0, 0.0))
    assert crush.side_wall_geometry(dict(wall, axis=1, inward=1)) == ((0.0, 0.008, 0.0), (0.0, 1.0, 0.0))
    assert crush.side_wall_push(wall, (-2.5, 1.0, 3.0)) == 2.5, "compression positive: the wall pushes inward"
    groups = crush.side_wall_groups(params, [wall])
    assert [(g["name"], g["wallName"], g["normalK"]) for g, _ in groups] == [
        ("x_high_wall_%d" % c, "x_high", cls["wall_k"]) for c, cls in enumerate(params["classes"])]
    assert groups[1][1] == (params["classes"][1]["tag"], params["classes"][1]["exact_mask"])
    grips = {"top_bit": 1 << 29, "bottom_bit": 1 << 30}
    savers = crush.grip_force_savers(grips, 7, 3, raw="raw")
    # dataset step n is saver step n + 1 (the forces of call n + 1)
    assert [(s["fileName"], s["beginTimeStep"], s["endTimeStep"], s["timeStepIncr"], s["tag"], s["mask"])
            for s in savers] == [("raw/grip_force_top.dat", 1, 8, 3, 1 << 29, 1 << 29),
                                 ("raw/grip_force_top_last.dat", 8, 8, 1, 1 << 29, 1 << 29),
                                 ("raw/grip_force_bottom.dat", 1, 8, 3, 1 << 30, 1 << 30),
                                 ("raw/grip_force_bottom_last.dat", 8, 8, 1, 1 << 30, 1 << 30)]
    free = crush.kinetic_energy_savers(6, 3, raw="raw", free_mask=3 << 29)
    assert [(s["tag"], s["mask"]) for s in free] == [(0, 3 << 29)]
    assert crush.stale_saver_files(["grip_force_top.dat"]) == ["grip_force_top.dat"]


def esys_servo_pushes_and_moves(crush, inputs):
    walls = [{"name": "x_low", "axis": 0, "position_m": -0.01, "inward": 1},
             {"name": "x_high", "axis": 0, "position_m": 0.01, "inward": -1},
             {"name": "y_low", "axis": 1, "position_m": -0.02, "inward": 1},
             {"name": "y_high", "axis": 1, "position_m": 0.02, "inward": -1}]
    # getWallForce is the wall's force on the spheres: inward is compression, up from the bottom platen
    pushes = crush.servo_pushes([(2.0, 0, 0), (-3.0, 0, 0), (0, 4.0, 0), (0, -5.0, 0)], walls, (0, 0, 6.0), (0, 0, -7.0))
    assert pushes == {"x_low": 2.0, "x_high": 3.0, "y_low": 4.0, "y_high": 5.0, "bottom": 6.0, "top": 7.0}, pushes
    servo = crush.shared.ServoWalls({"stress_Pa": 1.0, "consolidation_steps": 2, "ramp_steps": 1, "gain": 0.5,
                                     "max_move_m": 1e-3}, walls, -0.03, 0.03, [0.0, 1e-4, 2e-4].__getitem__)
    moves = crush.ServoMoves(servo)
    servo.walls[0]["position_m"] += 1e-4
    servo.z[1] -= 2e-4
    got = {name: (axis, move) for name, axis, move in moves.moves(servo)}
    assert got["x_low"] == (0, servo.walls[0]["position_m"] - (-0.01)) and got["top"] == (2, servo.z[1] - 0.03)
    assert got["y_high"] == (1, 0.0) and moves.at["x_low"] == -0.01 + got["x_low"][1]
    assert crush.read_servo(inputs, {"servo": None}) is None
    assert crush.SERVO_HEADER[0] == "step" and crush.SERVO_PATH == "servo_path.csv"


def yade_break_log_reads_back_to_the_same_doubles(crush, inputs):
    folder = tempfile.mkdtemp()
    rows = [(3, 0, 1, "tension", 0.1 + 0.2, 1.0 / 3.0, -2.5e-7, 0, 1.0000000000000002e-05, 7.0 / 9.0)]
    crush.write_break_log(os.path.join(folder, "breaks.txt"), crush.BREAK_LOG_HEADER, rows)
    with open(os.path.join(folder, "breaks.txt")) as f:
        lines = f.read().splitlines()
    assert lines[0].split() == crush.BREAK_LOG_HEADER
    words = lines[1].split()
    assert words[:4] == ["3", "0", "1", "tension"] and [float(w) for w in words[4:7]] == list(rows[0][4:7])
    assert float(words[-2]) == rows[0][-2] and float(words[-1]) == rows[0][-1]


def esys_break_checks_every_call_or_at_output_steps(crush, inputs):
    assert crush.break_check_calls(7, 3, True) == list(range(2, 10))
    assert crush.break_check_calls(7, 3, False) == [2, 5, 8, 9]  # output steps 0, 3, 6 and the last, 7
    savers, files = crush.break_check_savers(2, 7, 3, False, raw="raw")
    assert [(s["fileName"], s["beginTimeStep"], s["endTimeStep"], s["timeStepIncr"]) for s in savers] == [
        ("raw/break_check_0", 2, 8, 3), ("raw/break_check_0_last", 9, 9, 1),
        ("raw/break_check_1", 2, 8, 3), ("raw/break_check_1_last", 9, 9, 1)]
    assert all(s["fieldName"] == "strain" and s["fileFormat"] == "RAW_WITH_ID" for s in savers)
    assert files[5] == ["raw/break_check_0.1.dat", "raw/break_check_1.1.dat"]
    assert files[9] == ["raw/break_check_0_last.0.dat", "raw/break_check_1_last.0.dat"]
    savers, files = crush.break_check_savers(1, 7, 3, True, raw="raw")
    assert len(savers) == 1 and savers[0]["timeStepIncr"] == 1 and files[9] == ["raw/break_check_0.7.dat"]


def esys_break_watch_finds_the_missing_bonds(crush, inputs):
    folder = tempfile.mkdtemp()

    def bond_list(name, lines):
        path = os.path.join(folder, name)
        with open(path, "w") as f:
            f.write("".join(line + "\n" for line in lines))
        return path

    bonds = [(0, 1, 0), (1, 2, 0), (2, 3, 1)]
    files = {2: [bond_list("g0.0.dat", ["1 0 0 0 0 -0.001", "1 2 0 0 0 -0.0005"]), bond_list("g1.0.dat", ["2 3 0 0 0 0"])],
             3: [bond_list("g0.1.dat", ["2 1 0 0 0 -0.0006"]), bond_list("g1.1.dat", ["2 3 0 0 0 0"])]}
    watch = crush.BreakWatch(bonds, files, exact=True)
    where = {0: (0.0, 0.0, 0.0), 1: (2.0, 0.0, 0.0), 2: (4.0, 0.0, 0.0), 3: (6.0, 0.0, 0.0)}
    l0 = {(0, 1): 2.0, (1, 2): 2.0, (2, 3): 2.0}
    watch.check(2, where.get, l0)
    assert watch.rows == []  # every bond still listed
    watch.check(3, where.get, l0)
    # bond 0-1 is missing after call 3: broken at step 1, with the strain the list of call 2 gave it
    assert watch.rows == [(1, 0, 1, "tension", 1.0, 0.0, 0.0, 0.002)]
    assert not os.path.exists(files[2][0]) and os.path.exists(files[3][0])  # the last lists kept for the strains
    watch.finish()
    assert not os.path.exists(files[3][0]) and not os.path.exists(files[3][1])


CHECKS = {
    "yade": [yade_imports_without_yade, yade_reads_params_and_specimen, yade_stiffness_tables_are_the_laws,
             yade_parameter_mapping, yade_break_kind_and_output_rules, yade_writers_keep_every_bit,
             yade_break_log_reads_back_to_the_same_doubles],
    "esys": [esys_imports_without_esys, esys_reads_params_classes_and_groups, esys_null_break_ratio_is_infinite,
             esys_interaction_groups_from_params, esys_saver_schedule, esys_walls_follow_the_path_and_rebuild, esys_snapshot_rows_in_id_order,
             esys_side_walls_and_grips_from_boundary, esys_servo_pushes_and_moves,
             esys_break_checks_every_call_or_at_output_steps, esys_break_watch_finds_the_missing_bonds],
}


def main(engine, inputs, name):
    crush = load_driver(inputs)
    check = {c.__name__: c for c in CHECKS[engine]}[name]
    if check.__code__.co_argcount == 1:
        check(crush)
    else:
        check(crush, inputs)
    print("ok", name)


if __name__ == "__main__":
    main(*sys.argv[1:])
