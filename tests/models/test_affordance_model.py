"""Affordance induction: TRANSFER BY ATTRIBUTE, the Bayesian relevance model, and both together."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch
from scipy.stats import multivariate_normal

from gxprob.errors import ShapeError, ValidationError
from gxprob.models.affordance import AffordanceBelief, AffordanceModel
from gxprob.models.base import NormalStats, normal_log_marginal
from gxprob.models.induction import TransferByAttribute, transfer_by_attribute
from gxprob.models.relevance import RelevanceModel

# Fig. 3 of Hjelm et al. 2014: elongation (b/a, c/a).
SPRAY, CUBOID, POTATO, CYLINDER = (0.34, 0.19), (0.54, 0.26), (0.76, 0.28), (0.46, 0.16)
BOX = (0.95, 0.9)  # a box that is not elongated


def elo(v):
    """Attribute values with the elongation only."""
    return {"elongation": np.asarray(v, dtype=float)}


@pytest.fixture
def elongation(make_attribute):
    return make_attribute("elongation", 2, scale=0.07, epsilon=0.03)


def fig4(attr, cls=AffordanceModel):
    """Fig. 4 of Hjelm et al. 2014: spray and salt cuboid positive, mashed potato negative for pour."""
    m = cls([attr], "pour") if cls is AffordanceModel else cls([attr])
    m.update("spray", elo(SPRAY), True)
    m.update("salt cuboid", elo(CUBOID), True)
    m.update("mashed potato", elo(POTATO), False)
    return m


# --------------------------------------------------------------------------------------------- rule
def brute_rule(query, examples, eps):
    """The algorithm box with explicit loops; examples are (x, current label, ever negative)."""
    pos = [x for x, y, _ in examples if y]
    neg = [x for x, y, _ in examples if not y]
    shown_neg = [x for x, _, n in examples if n]
    if not pos:
        return False, True
    irrelevant = any(math.dist(p, e) <= eps for p in pos for e in shown_neg)
    if irrelevant:
        return True, True
    d_pos = min(math.dist(p, query) for p in pos)
    d_neg = min((math.dist(e, query) for e in neg), default=math.inf)
    return d_pos <= d_neg, False


def test_fig4_rule_by_hand(elongation):
    rule = fig4(elongation, TransferByAttribute)
    d = rule.decide(elo(CYLINDER))
    assert d.affords
    # nearest positive: the spray, sqrt(0.12^2 + 0.03^2); nearest negative: the potato,
    # sqrt(0.3^2 + 0.12^2)
    assert d.nearest_positive["elongation"] == pytest.approx(math.hypot(0.12, 0.03), abs=1e-12)
    assert d.nearest_negative["elongation"] == pytest.approx(math.hypot(0.30, 0.12), abs=1e-12)
    assert not d.irrelevant["elongation"]
    assert not rule.decide(elo(POTATO)).affords
    assert not rule.decide(elo(BOX)).affords


def test_relabelling_the_potato_makes_elongation_irrelevant(elongation):
    rule = fig4(elongation, TransferByAttribute)
    rule.update("mashed potato", elo(POTATO), True)  # supersedes the negative label
    assert rule.irrelevant == {"elongation": True}
    assert rule.example("mashed potato").ever_negative
    assert rule.n_negative == 0
    assert rule.decide(elo(BOX)).affords
    rule.remove("mashed potato")  # withdrawn: nothing coincides any more
    assert rule.irrelevant == {"elongation": False}
    rule.update("mashed potato", elo(POTATO), True)  # relabel as remove + update: still remembered
    assert rule.irrelevant == {"elongation": True}
    rule.remove("mashed potato", forget=True)
    rule.update("mashed potato", elo(POTATO), True)  # forgotten: a plain positive now
    assert rule.irrelevant == {"elongation": False}
    assert rule.to_dict()["shown_negative"] == []


def test_epsilon_threshold_between_different_objects(make_attribute):
    attr = make_attribute("elongation", 2, epsilon=0.05)
    rule = TransferByAttribute([attr])
    rule.update("neg", elo((0.5, 0.5)), False)
    rule.update("pos", elo((0.5, 0.5 + 0.0501)), True)
    assert not rule.irrelevant["elongation"]
    rule.update("pos2", elo((0.5 + 0.03, 0.5 + 0.0399)), True)  # distance 0.0499 <= epsilon
    assert rule.irrelevant["elongation"]
    assert rule.decide(elo((0.9, 0.9))).affords  # irrelevant attributes are skipped


def test_no_negatives_passes_and_no_positives_affords_nothing(elongation):
    rule = TransferByAttribute([elongation])
    assert not rule.decide(elo(CYLINDER)).affords
    rule.update("potato", elo(POTATO), False)
    assert not rule.decide(elo(POTATO)).affords
    rule2 = TransferByAttribute([elongation])
    rule2.update("spray", elo(SPRAY), True)
    d = rule2.decide(elo(BOX))
    assert d.affords and d.nearest_negative["elongation"] == math.inf


@pytest.mark.parametrize("seed", range(6))
def test_rule_equals_brute_force_after_random_edits(make_attribute, seed):
    """Random updates, supersessions and removals; the incremental rule equals the brute force."""
    rng = np.random.default_rng(seed)
    eps = 0.08
    attrs = [make_attribute("a", 2, epsilon=eps), make_attribute("b", 1, epsilon=eps)]
    rule = TransferByAttribute(attrs)
    truth: dict[int, tuple[dict, bool, bool]] = {}
    shown_negative: set[int] = set()  # survives remove, unless forgotten
    for _ in range(80):
        key = int(rng.integers(0, 15))
        if key in truth and rng.random() < 0.3:
            forget = bool(rng.random() < 0.3)
            rule.remove(key, forget=forget)
            del truth[key]
            if forget:
                shown_negative.discard(key)
            continue
        x = {"a": rng.uniform(0, 1, 2), "b": rng.uniform(0, 1, 1)}
        y = bool(rng.random() < 0.6)
        if not y:
            shown_negative.add(key)
        rule.update(key, x, y)
        truth[key] = (x, y, key in shown_negative)
    assert sorted(rule.keys()) == sorted(truth)
    for _ in range(20):
        q = {"a": rng.uniform(0, 1, 2), "b": rng.uniform(0, 1, 1)}
        got = rule.decide(q)
        ok = True
        for name in ("a", "b"):
            exs = [(tuple(x[name]), y, n) for x, y, n in truth.values()]
            passes, irr = brute_rule(tuple(q[name]), exs, eps)
            assert got.irrelevant[name] == (irr and any(y for _, y, _ in exs))
            ok = ok and passes
        assert got.affords == (ok and any(y for _, y, _ in truth.values()))
    # the function form agrees with the class
    pos = [x for x, y, n in truth.values() if y and not n]
    former = [x for x, y, n in truth.values() if y and n]
    neg = [x for x, y, _ in truth.values() if not y]
    q = {"a": rng.uniform(0, 1, 2), "b": rng.uniform(0, 1, 1)}
    assert transfer_by_attribute(q, pos, neg, attrs, former_negatives=former) == rule.decide(q)


def test_rule_merge_and_round_trip(elongation):
    a = TransferByAttribute([elongation])
    b = TransferByAttribute([elongation])
    a.update("spray", elo(SPRAY), True)
    b.update("potato", elo(POTATO), False)
    b.update("spray", elo(SPRAY), True)
    m = a.merge(b)
    assert sorted(m.keys()) == ["potato", "spray"] and len(a) == 1
    assert m.decide(elo(CYLINDER)) == fig4(elongation, TransferByAttribute).decide(elo(CYLINDER))
    c = TransferByAttribute.from_dict(json.loads(json.dumps(m.to_dict())), [elongation])
    assert c.to_dict() == m.to_dict()
    # a history of the other side reaches an example of this side
    c = TransferByAttribute([elongation])
    c.update("potato", elo(POTATO), False)
    c.remove("potato")
    d = TransferByAttribute([elongation])
    d.update("potato", elo(POTATO), True)
    assert not d.irrelevant["elongation"]
    assert d.merge(c).irrelevant["elongation"] and c.merge(d).irrelevant["elongation"]
    b.update("spray", elo(CUBOID), True)
    with pytest.raises(ValidationError, match="different examples"):
        a.merge(b)


# ---------------------------------------------------------------------------------- Bayesian model
def brute_log_marginal(x, m0, s0, t):
    """log p(x_1..n) per dimension from the joint Gaussian: cov = t^2 I + s0^2 11^T."""
    x = np.atleast_2d(x)
    n = len(x)
    if n == 0:
        return 0.0
    cov = t**2 * np.eye(n) + s0**2 * np.ones((n, n))
    return sum(multivariate_normal(np.full(n, m0), cov).logpdf(x[:, j]) for j in range(x.shape[1]))


def brute_relevance(pos, neg, m0, s0, tau, pop, rho0=0.5, tau_neg=None):
    pos, neg = np.reshape(pos, (-1, 2)), np.reshape(neg, (-1, 2))
    tau_neg = tau if tau_neg is None else tau_neg
    l1 = (
        math.log(rho0)
        + brute_log_marginal(pos, m0, s0, tau)
        + brute_log_marginal(neg, m0, s0, tau_neg)
    )
    l0 = math.log(1 - rho0) + brute_log_marginal(np.vstack([pos, neg]), m0, s0, pop)
    return l1, l0


def brute_predictive(x, pos, neg, m0, s0, tau, pop, rho0=0.5, tau_neg=None):
    """P(y=1 | x, D) from the joint p(labels) p(D, x | labels), summed over the relevance."""
    log_joint = []
    for y in (0, 1):
        P = np.vstack([np.reshape(pos, (-1, 2))] + ([np.reshape(x, (1, 2))] if y else []))
        N = np.vstack([np.reshape(neg, (-1, 2))] + ([] if y else [np.reshape(x, (1, 2))]))
        n1, n0 = len(P), len(N)
        log_labels = (
            math.lgamma(n1 + 1) + math.lgamma(n0 + 1) - math.lgamma(n1 + n0 + 2)
        )  # Beta(1,1)
        log_joint.append(
            log_labels + np.logaddexp(*brute_relevance(P, N, m0, s0, tau, pop, rho0, tau_neg))
        )
    return 1 / (1 + math.exp(log_joint[0] - log_joint[1]))


POP = 1 / math.sqrt(12)  # population std of an attribute on [0, 1]


def test_log_marginal_matches_joint_gaussian():
    rng = np.random.default_rng(0)
    x = rng.uniform(0, 1, (5, 3))
    st = NormalStats(3)
    for row in x:
        st.add(row)
    m0, s0, t = np.array([0.5, 0.4, 0.6]), np.array([0.3, 0.2, 1.0]), np.array([0.07, 0.1, 0.2])
    brute = sum(brute_log_marginal(x[:, [j]], m0[j], s0[j], t[j]) for j in range(3))
    assert normal_log_marginal(st, m0, s0, t) == pytest.approx(brute, abs=1e-9)


@pytest.mark.parametrize("scale", [0.05, 0.07, 0.09])
def test_relevance_and_predictive_equal_brute_force(make_attribute, scale):
    attr = make_attribute("elongation", 2, scale=scale)
    m = RelevanceModel([attr])
    for x, y in ((SPRAY, True), (CUBOID, True), (POTATO, False)):
        m.update(elo(x), y)
    l1, l0 = brute_relevance([SPRAY, CUBOID], [POTATO], 0.5, POP, scale, POP)
    assert m.get()["elongation"] == pytest.approx(1 / (1 + math.exp(l0 - l1)), abs=1e-9)
    for q in (CYLINDER, POTATO, BOX):
        brute = brute_predictive(q, [SPRAY, CUBOID], [POTATO], 0.5, POP, scale, POP)
        assert m.predict(elo(q)) == pytest.approx(brute, abs=1e-9)


def test_a_one_sided_attribute_lets_the_negatives_spread(make_attribute):
    """``negative_scale``: the not-afforded class spreads by its own figure (here the population's)
    in the relevance posterior and the predictive, against the brute-force joint Gaussians; a
    spread of negatives that makes a two-class attribute irrelevant leaves a one-sided one
    relevant."""
    pos = [(0.85, 0.9), (0.9, 0.88), (0.88, 0.93)]
    neg = [(0.1, 0.2), (0.9, 0.85), (0.4, 0.6), (0.2, 0.9)]  # everything else, one near the class
    two = RelevanceModel([make_attribute("elongation", 2, scale=0.07)])
    one = RelevanceModel([make_attribute("elongation", 2, scale=0.07, negative_scale=POP)])
    for m in (two, one):
        for x in pos:
            m.update(elo(x), True)
        for x in neg:
            m.update(elo(x), False)
    l1, l0 = brute_relevance(pos, neg, 0.5, POP, 0.07, POP, tau_neg=POP)
    assert one.get()["elongation"] == pytest.approx(1 / (1 + math.exp(l0 - l1)), abs=1e-9)
    for q in ((0.87, 0.9), (0.3, 0.5), BOX):
        brute = brute_predictive(q, pos, neg, 0.5, POP, 0.07, POP, tau_neg=POP)
        assert one.predict(elo(q)) == pytest.approx(brute, abs=1e-9)
    assert two.get()["elongation"] < 0.01 < 0.99 < one.get()["elongation"]
    assert one.predict(elo((0.87, 0.9))) > 0.5 > one.predict(elo((0.3, 0.5)))


def test_one_sided_relevance_matches_pyro_model(make_attribute, importance):
    """The Pyro program draws the negatives with ``negative_scale`` too (the same check as
    :func:`test_relevance_matches_pyro_model`, 5 standard errors)."""
    attr = make_attribute("elongation", 2, scale=0.15, negative_scale=0.25)
    _check_relevance_against_pyro(
        attr, [SPRAY, CUBOID, POTATO, BOX], [1.0, 1.0, 0.0, 0.0], importance, seed=2
    )


@pytest.mark.parametrize("scale", [0.05, 0.07, 0.09])
def test_fig4_bayesian(make_attribute, scale):
    """Fig. 4 of Hjelm et al. 2014 for the range of class spreads an elongation attribute plausibly has."""
    m = fig4(make_attribute("elongation", 2, scale=scale, epsilon=0.03))
    cyl, potato = m.predict(elo(CYLINDER)), m.predict(elo(POTATO))
    assert cyl.probability > 0.5 and cyl.decision and cyl.rule_decision
    assert potato.probability < 0.5 and not potato.decision and not potato.rule_decision
    before = m.get()["elongation"]
    m.relabel("mashed potato", True)
    after = m.get()["elongation"]
    assert after < 0.5 and after < before  # spread positives are better explained as a population
    box = m.predict(elo(BOX))
    assert box.rule_decision and box.evidence["elongation"].irrelevant_by_rule
    assert box.probability > 0.5


def test_positive_non_elongated_object_lowers_relevance(elongation):
    m = fig4(elongation)
    before = m.get()["elongation"]
    m.update("box", elo(BOX), True)
    assert m.get()["elongation"] < before


def _check_relevance_against_pyro(attr, X, y, importance, seed: int) -> None:
    """P(r = 1 | D) of the closed form against the self-normalised importance estimate of the
    Pyro model (prior proposals, 2^17 particles), within 5 of its standard errors."""
    m = RelevanceModel([attr])
    X, y = np.array(X), np.array(y)
    for xi, yi in zip(X, y, strict=True):
        m.update(elo(xi), bool(yi))
    P = 1 << 17
    w, trace, _ = importance(
        m.model, {"elongation": torch.tensor(X)}, torch.tensor(y), num_samples=P, seed=seed
    )
    ess = float(1 / (w**2).sum())
    assert ess > 1000
    r = trace.nodes["relevant_elongation"]["value"].reshape(P)
    est = float((w * r).sum())
    p = m.get()["elongation"]
    # Tolerance: 5 standard errors of a self-normalised estimate of a probability.
    assert est == pytest.approx(p, abs=5 * math.sqrt(p * (1 - p) / ess))


def test_relevance_matches_pyro_model(make_attribute, importance):
    # A broader class spread than the paper's, so that prior proposals reach the narrow classes:
    # ESS ~ 3000 of 2^17 particles.
    attr = make_attribute("elongation", 2, scale=0.15)
    _check_relevance_against_pyro(attr, [SPRAY, CUBOID, POTATO], [1.0, 1.0, 0.0], importance, 0)


def test_predictive_matches_pyro_model(make_attribute, importance):
    """P(y | x, D) is the ratio of the model evidences of D plus (x, y) for y = 1 and y = 0."""
    attr = make_attribute("elongation", 2, scale=0.15)
    m = RelevanceModel([attr])
    for x, y in ((SPRAY, True), (CUBOID, True), (POTATO, False)):
        m.update(elo(x), y)
    P = 1 << 17
    log_evidence = []
    for y_q in (0.0, 1.0):
        X = torch.tensor([SPRAY, CUBOID, POTATO, CYLINDER], dtype=torch.float64)
        y = torch.tensor([1.0, 1.0, 0.0, y_q], dtype=torch.float64)
        _, _, log_w = importance(m.model, {"elongation": X}, y, num_samples=P, seed=1)
        log_evidence.append(float(torch.logsumexp(log_w, 0)) - math.log(P))
    est = 1 / (1 + math.exp(log_evidence[0] - log_evidence[1]))
    # Tolerance 0.03: the log evidences each carry a Monte Carlo error of about 1/sqrt(ESS) ~ 0.02.
    assert est == pytest.approx(m.predict(elo(CYLINDER)), abs=0.03)


def test_streaming_contract(make_attribute):
    attrs = [make_attribute("a", 2, scale=0.1), make_attribute("b", 1, scale=0.2)]
    rng = np.random.default_rng(7)
    data = [
        ({"a": rng.uniform(0, 1, 2), "b": rng.uniform(0, 1, 1)}, bool(rng.random() < 0.5))
        for _ in range(30)
    ]
    whole = RelevanceModel(attrs)
    for i in rng.permutation(30):
        whole.update(*data[i])
    # batch: the brute-force joint Gaussians of all the data at once
    for name, dim, tau in (("a", 2, 0.1), ("b", 1, 0.2)):
        pos = np.array([x[name] for x, y in data if y])
        neg = np.array([x[name] for x, y in data if not y])
        allx = np.array([x[name] for x, _ in data])
        l1 = sum(
            brute_log_marginal(c[:, [j]], 0.5, POP, tau) for c in (pos, neg) for j in range(dim)
        )
        l0 = sum(brute_log_marginal(allx[:, [j]], 0.5, POP, POP) for j in range(dim))
        assert whole.get()[name] == pytest.approx(1 / (1 + math.exp(l0 - l1)), abs=1e-6)
    left, right = RelevanceModel(attrs), RelevanceModel(attrs)
    for i, (x, y) in enumerate(data):
        (left if i % 3 else right).update(x, y)
    merged = left.merge(right)
    assert merged.get() == pytest.approx(whole.get(), abs=1e-12)
    assert left.n_positive + right.n_positive == merged.n_positive == whole.n_positive
    q = {"a": [0.3, 0.3], "b": [0.9]}
    ref = whole.predict(q)
    whole.update(q, True)
    whole.remove(q, True)
    assert whole.predict(q) == pytest.approx(ref, abs=1e-12)
    back = RelevanceModel.from_dict(json.loads(json.dumps(whole.to_dict())), attrs)
    assert back.get() == whole.get() and back.predict(q) == whole.predict(q)


def test_empty_model_is_undecided(elongation):
    m = AffordanceModel([elongation], "pour")
    b = m.predict(elo(CYLINDER))
    assert b.probability == pytest.approx(0.5, abs=1e-12)
    assert not b.decision and not b.rule_decision
    assert b.evidence["elongation"].relevance == pytest.approx(0.5)


# ------------------------------------------------------------------------------- AffordanceModel
def test_belief_fields(elongation):
    b = fig4(elongation).predict(elo(CYLINDER))
    assert isinstance(b, AffordanceBelief) and b.task == "pour"
    ev = b.evidence["elongation"]
    assert ev.nearest_positive == pytest.approx(math.hypot(0.12, 0.03))
    assert ev.nearest_negative == pytest.approx(math.hypot(0.30, 0.12))
    assert 0 < ev.relevance < 1 and not ev.irrelevant_by_rule and ev.passes_rule
    assert b.decision == (b.probability > 0.5)
    json.dumps(b.to_dict())


@pytest.mark.parametrize("seed", range(3))
def test_shuffled_keyed_updates_equal_batch_and_remove_undoes(make_attribute, seed):
    attrs = [make_attribute("a", 2, scale=0.1), make_attribute("b", 1, scale=0.2)]
    rng = np.random.default_rng(seed)
    data = {
        f"o{i}": ({"a": rng.uniform(0, 1, 2), "b": rng.uniform(0, 1, 1)}, bool(rng.random() < 0.5))
        for i in range(20)
    }
    ordered, shuffled = AffordanceModel(attrs, "t"), AffordanceModel(attrs, "t")
    for k, (x, y) in data.items():
        ordered.update(k, x, y)
    for k in rng.permutation(list(data)):
        shuffled.update(str(k), *data[str(k)])
    q = {"a": [0.5, 0.2], "b": [0.4]}
    assert shuffled.get() == pytest.approx(ordered.get(), abs=1e-6)
    assert shuffled.predict(q).probability == pytest.approx(
        ordered.predict(q).probability, abs=1e-6
    )
    assert shuffled.predict(q).rule_decision == ordered.predict(q).rule_decision
    ref = ordered.to_dict()
    ordered.update("extra", q, False)
    ex = ordered.remove("extra")
    assert ex.afforded is False and ex.ever_negative
    assert ordered.get() == pytest.approx(AffordanceModel.from_dict(ref, attrs).get(), abs=1e-12)
    assert sorted(ordered.keys()) == sorted(data)


def test_supersede_relabel_and_merge(elongation):
    m = fig4(elongation)
    m.update("mashed potato", elo(POTATO), False)  # same label again: no double counting
    assert len(m) == 3 and m.relevance.n_negative == 1
    left = AffordanceModel([elongation], "pour")
    left.update("spray", elo(SPRAY), True)
    right = AffordanceModel([elongation], "pour")
    right.update("spray", elo(SPRAY), True)
    right.update("salt cuboid", elo(CUBOID), True)
    right.update("mashed potato", elo(POTATO), False)
    merged = left.merge(right)
    assert merged.get() == pytest.approx(m.get(), abs=1e-12)
    got, want = merged.predict(elo(CYLINDER)), m.predict(elo(CYLINDER))
    assert got.probability == pytest.approx(want.probability, abs=1e-12)
    assert got.rule_decision == want.rule_decision
    assert len(left) == 1


def test_stats_snapshot_and_rebuild(elongation, make_attribute):
    m = fig4(elongation)
    m.relabel("mashed potato", True)
    stats = json.loads(json.dumps(m.stats_to_dict()))
    examples = [(k, m.example(k).x, m.example(k).afforded, m.example(k).ever_negative) for k in m]
    rebuilt = AffordanceModel.from_stats(stats, examples, [elongation], "pour", verify=True)
    assert rebuilt.predict(elo(BOX)) == m.predict(elo(BOX))
    full = AffordanceModel.from_dict(json.loads(json.dumps(m.to_dict())), [elongation])
    assert full.to_dict() == m.to_dict()
    with pytest.raises(ValidationError, match="disagree"):
        AffordanceModel.from_stats(stats, examples[:2], [elongation], "pour", verify=True)
    with pytest.raises(ValidationError, match="rebuild"):
        AffordanceModel.from_dict(m.to_dict(), [make_attribute("elongation", 2, scale=0.2)])
    # the O(1) part does not grow with the examples
    big = AffordanceModel([elongation], "pour")
    rng = np.random.default_rng(0)
    for i in range(500):
        big.update(i, elo(rng.uniform(0, 1, 2)), bool(i % 2))
    assert big.stats_to_dict().keys() == m.stats_to_dict().keys()
    assert len(json.dumps(big.stats_to_dict())) < 2 * len(json.dumps(m.stats_to_dict()))


def test_bad_input_leaves_the_model_unchanged(elongation):
    m = fig4(elongation)
    ref = m.to_dict()
    with pytest.raises(ValidationError, match="True or False"):
        m.update("x", elo(BOX), 1)
    with pytest.raises(ValidationError, match="key"):
        m.update("", elo(BOX), True)
    with pytest.raises(ValidationError, match="not finite"):
        m.update("x", elo((np.inf, 0.1)), True)
    with pytest.raises(ShapeError):
        m.update("x", {"elongation": [0.1]}, True)
    with pytest.raises(ValidationError, match="misses"):
        m.predict({"roundness": [1.0]})
    with pytest.raises(ValidationError, match="no example"):
        m.remove("unknown")
    with pytest.raises(ValidationError, match="prior_relevance"):
        AffordanceModel([elongation], prior_relevance=1.0)
    assert m.to_dict() == ref


def test_update_is_vectorised_and_fast(make_attribute):
    """Affordance updates and queries stay in the sub-millisecond range with 5,000 examples."""
    import time

    attrs = [make_attribute("a", 2), make_attribute("b", 1)]
    m = AffordanceModel(attrs)
    rng = np.random.default_rng(0)
    X = rng.uniform(0, 1, (5000, 3))
    for i, x in enumerate(X):
        m.update(i, {"a": x[:2], "b": x[2:]}, bool(i % 3))
    t0 = time.perf_counter()
    for i in range(50):
        m.update(f"n{i}", {"a": X[i, :2], "b": X[i, 2:]}, True)
        m.predict({"a": X[i, :2], "b": X[i, 2:]})
    per_call = (time.perf_counter() - t0) / 100
    assert per_call < 5e-3  # generous for a loaded 2-core machine; typically ~0.2 ms
