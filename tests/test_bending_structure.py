"""Bending-torsion blades: the structure (typical section) and its rotor-file keys."""
import numpy as np
import pytest
from numpy.testing import assert_allclose

from detune_sim.errors import BadInput
from detune_sim.rotor import BendingTorsionStructure, Rotor, RotorStructure

N = 12
BT_KEYS = ('model = "bending-torsion"\nx_alpha = 0.1\nbending_frequencies = 0.7\n'
           'damping_g_bending = 0.001\n')


def bt_text(extra=BT_KEYS, case=1):
    return Rotor.paper(case).to_toml().replace("[structure]\n", "[structure]\n" + extra)


def test_mass_matrix_is_the_kinetic_energy_of_point_masses():
    """1/2 q'^T M_s q' pi rho b^4 = sum_i 1/2 m_i (c h' - xi_i alpha')^2 for point masses m_i at
    xi_i aft of the axis whose m, S = m x_alpha b and I = m r_alpha^2 b^2 are the blade's."""
    rho, b = 1.3, 0.04
    xi = np.array([-0.7, 0.2, 0.9]) * b                    # three masses, metres aft of the axis
    mi = np.array([2.0, 1.0, 1.5])
    m, s, i = mi.sum(), (mi * xi).sum(), (mi * xi ** 2).sum()
    mu, x_alpha, r_alpha = m / (np.pi * rho * b ** 2), s / (m * b), np.sqrt(i / (m * b * b))
    st = BendingTorsionStructure(mu, r_alpha, 1.0, 0.0, x_alpha, 0.6, 0.0)
    rng = np.random.default_rng(1)
    for hdot, adot in rng.standard_normal((5, 2)):       # h' on the chord, alpha' rad
        q = np.array([hdot, adot])
        t_points = 0.5 * np.sum(mi * (2 * b * hdot - xi * adot) ** 2)
        assert_allclose(0.5 * q @ st.mass_matrix() @ q * np.pi * rho * b ** 4, t_points,
                        rtol=1e-13)


def test_vacuum_frequencies_are_the_roots_of_the_frequency_equation():
    """det(K - w^2 M_s) = 0 per blade: (4 mu)(mu r^2)(1 - x^2/r^2) w^4 - 4 mu^2 r^2 (f_h^2 +
    f_a^2) w^2 + 4 mu^2 r^2 f_h^2 f_a^2 = 0, divided by 4 mu^2 r^2."""
    fh, fa, x, r = 0.7, 1.04, 0.25, 0.6
    st = BendingTorsionStructure(150.0, r, fa, 0.0, x, fh, 0.0)
    w2 = np.roots([1 - x * x / (r * r), -(fh ** 2 + fa ** 2), fh ** 2 * fa ** 2])
    assert_allclose(st.vacuum_frequencies(), np.sort(np.sqrt(w2.real)), rtol=1e-13)
    plain = BendingTorsionStructure(150.0, r, fa, 0.0, 0.0, fh, 0.0)
    assert_allclose(plain.vacuum_frequencies(), [fh, fa], rtol=1e-14)


def test_structure_views_and_validation():
    st = BendingTorsionStructure.from_torsion(RotorStructure.alternate(N, 0.08), 0.7, 0.1, 0.002)
    assert st.n_blades == N and st.n_dofs == 2 * N and st.dofs == 2
    assert_allclose(st.dof_mass, np.r_[np.full(N, 800.0), np.full(N, 200.0 / 3)], rtol=1e-15)
    assert_allclose(st.dof_freq[N:], st.freq_ratio)
    assert st.torsion == RotorStructure.alternate(N, 0.08)
    assert st.repeats(2) and not st.repeats(1)
    assert hash(st) == hash(BendingTorsionStructure.from_torsion(
        RotorStructure.alternate(N, 0.08), 0.7, 0.1, 0.002))
    assert st != st.torsion
    with pytest.raises(ValueError, match="x_alpha"):
        BendingTorsionStructure.from_torsion(RotorStructure.tuned(N), 0.7, 0.6)
    with pytest.raises(ValueError, match="bending_freq_ratio"):
        BendingTorsionStructure.from_torsion(RotorStructure.tuned(N), 0.0)
    with pytest.raises(ValueError, match="bending_damping"):
        BendingTorsionStructure.from_torsion(RotorStructure.tuned(N), 0.7, 0.0, -1e-3)
    with pytest.raises(ValueError, match="x_alpha has 3 values"):
        BendingTorsionStructure.from_torsion(RotorStructure.tuned(N), 0.7, [0.1, 0.2, 0.3])


@pytest.mark.parametrize("extra", [
    BT_KEYS,
    'model = "bending-torsion"\nbending_frequencies = 0.8\nbending_pattern = "alternate"\n'
    'bending_detuning = 0.06\nbending_high = "even"\n',
    'model = "bending-torsion"\nbending_frequencies = 0.65\nbending_pattern = "random"\n'
    'bending_std = 0.02\nbending_seed = 3\nx_alpha = [0.1, 0.2, 0.1, 0.2, 0.1, 0.2, 0.1, 0.2, '
    '0.1, 0.2, 0.1, 0.2]\n',
    'model = "bending-torsion"\nbending_frequencies = [0.5, 0.6, 0.7, 0.8, 0.5, 0.6, 0.7, 0.8, '
    '0.5, 0.6, 0.7, 0.8]\ndamping_g_bending = 0.01\n'])
def test_bending_torsion_rotor_file_round_trips(extra):
    rotor = Rotor.from_text(bt_text(extra), "bt.toml")
    assert rotor.dofs == 2 and isinstance(rotor.structure, BendingTorsionStructure)
    again = Rotor.from_text(rotor.to_toml(), "again.toml")
    assert again == rotor
    assert again.to_toml() == rotor.to_toml()


def test_bending_patterns_scale_the_one_value():
    alt = Rotor.from_text(bt_text('model = "bending-torsion"\nbending_frequencies = 0.8\n'
                                  'bending_pattern = "alternate"\nbending_detuning = 0.06\n'
                                  'bending_high = "even"\n'), "a.toml").structure
    assert_allclose(alt.bending_freq_ratio[:2], [0.8 * 1.03, 0.8 * 0.97], rtol=1e-15)
    rnd = Rotor.from_text(bt_text('model = "bending-torsion"\nbending_frequencies = 0.65\n'
                                  'bending_pattern = "random"\nbending_std = 0.02\n'
                                  'bending_seed = 3\n'), "r.toml").structure
    expect = 0.65 * (1 + 0.02 * np.random.default_rng(3).standard_normal(N))
    assert_allclose(rnd.bending_freq_ratio, expect, rtol=1e-15)
    assert Rotor.from_text(bt_text(), "t.toml").structure.torsion == Rotor.paper(1).structure


def test_torsion_files_are_unchanged():
    for case in (1, 2, 3, 4, 5):
        rotor = Rotor.paper(case)
        assert "model" not in rotor.to_toml() and rotor.dofs == 1
        explicit = bt_text('model = "torsion"\n', case)
        assert Rotor.from_text(explicit, "t.toml") == rotor


@pytest.mark.parametrize("extra, line, message", [
    ('model = "bending"\n', 15, "[structure] model: must be one of torsion, bending-torsion"),
    ('x_alpha = 0.1\n', 15, '[structure] x_alpha: belongs to model = "bending-torsion"'),
    ('bending_frequencies = 0.7\n', 15, "[structure] bending_frequencies: belongs to model"),
    ('model = "bending-torsion"\n', 15, "[structure] model: bending-torsion needs "
                                        "bending_frequencies"),
    (BT_KEYS.replace("0.1", "0.58"), 16, "[structure] x_alpha: must have |x_alpha| < r_alpha"),
    (BT_KEYS.replace("= 0.7", "= 0"), 17, "[structure] bending_frequencies: must be a number > 0"),
    (BT_KEYS.replace("= 0.7", "= [0.7, 0.8]"), 17, "bending_frequencies: has 2 values for 12"),
    (BT_KEYS.replace("0.001", "-0.001"), 18, "[structure] damping_g_bending: must be a number >= 0"),
    (BT_KEYS + 'bending_std = 0.01\n', 19, 'bending_std: belongs to bending_pattern = "random"'),
    (BT_KEYS + 'bending_pattern = "alternate"\n', 19, "alternate needs bending_detuning"),
    (BT_KEYS + 'bending_pattern = "wave"\n', 19, "bending_pattern: must be one of tuned"),
    (BT_KEYS.replace("= 0.7", "= [0.7]") + 'bending_pattern = "tuned"\n', 19,
     "give either bending_frequencies"),
    (BT_KEYS + 'bending_freqs = 0.7\n', 19, "unknown key (did you mean bending_frequencies?)"),
])
def test_bad_bending_keys_give_one_line_errors(extra, line, message):
    with pytest.raises(BadInput) as err:
        Rotor.from_text(bt_text(extra), "bt.toml")
    text = str(err.value)
    assert "\n" not in text and text.startswith(f"bt.toml:{line}: ") and message in text, text
