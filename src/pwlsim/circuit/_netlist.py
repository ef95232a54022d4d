"""Circuit (user-facing builder) and Netlist (validated, expanded, indexed).

Topology rules, checked by :meth:`Circuit.compile`:

* names are unique; nodes are non-empty strings; the ground node (``"0"`` by
  default) exists;
* every node has at least two connections;
* every node is connected to ground through some path of elements (switches
  counted as closed). A part of the circuit with no connection at all to the
  rest has an undefined potential and is an error (give it its own reference by
  connecting one of its nodes to ground). Parts connected to the rest only
  through inductors -- the battery side of the open-winding dual inverter, a star
  point of windings -- are legal: their potential follows from the inductor
  currents (no zero-sequence current can flow) and is computed exactly per
  switch configuration;
* no loop made only of voltage sources and capacitors;
* no cutset made only of current sources and inductors that contains a current
  source (inductor-only cutsets are legal: the star point of a machine, a boost
  inductor in DCM -- their currents are constrained, not states).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from .._errors import CircuitError
from ._components import Component, Primitive

__all__ = ["Circuit", "Netlist", "parse_probe"]


class _UnionFind:
    def __init__(self, n):
        self.p = list(range(n))

    def find(self, a):
        while self.p[a] != a:
            self.p[a] = self.p[self.p[a]]
            a = self.p[a]
        return a

    def union(self, a, b):
        ra, rb = self.find(a), self.find(b)
        if ra == rb:
            return False
        self.p[ra] = rb
        return True


class Circuit:
    """A circuit under construction: components and probes.

    Parameters
    ----------
    name : str
        Circuit name (stored in result files).
    components : iterable of Component, optional
    probes : iterable of str, optional
        Quantities to record: ``"V(node)"``, ``"V(n1,n2)"``, ``"I(element)"``.
    ground : str, optional
        Name of the reference node. Default ``"0"``.

    Examples
    --------
    >>> from pwlsim.circuit import Circuit, VoltageSource, Resistor, Capacitor
    >>> c = Circuit("rc")
    >>> c.add(VoltageSource("V1", "in", "0", value=1.0))  # doctest: +ELLIPSIS
    <pwlsim.circuit._netlist.Circuit object at ...>
    >>> _ = c.add(Resistor("R1", "in", "out", R=1e3)).add(Capacitor("C1", "out", "0", C=1e-6))
    >>> net = c.compile()
    >>> net.n_states
    1
    """

    def __init__(self, name="circuit", components=(), probes=(), ground="0"):
        if not isinstance(name, str) or not name:
            raise CircuitError(f"circuit name must be a non-empty string, got {name!r}")
        self.name = name
        self.ground = ground
        self.components: list[Component] = []
        self.probes: list[str] = []
        for c in components:
            self.add(c)
        for p in probes:
            self.probe(p)

    def add(self, component):
        """Add a component; returns the circuit (chainable)."""
        if not isinstance(component, Component):
            raise CircuitError(f"circuit {self.name}: {component!r} is not a pwlsim component")
        self.components.append(component)
        return self

    def probe(self, *names):
        """Add probes (``"V(out)"``, ``"I(L1)"``...); returns the circuit."""
        for n in names:
            if not isinstance(n, str):
                raise CircuitError(f"probe {n!r} must be a string")
            self.probes.append(n.strip())
        return self

    def compile(self):
        """Validate and expand into a :class:`Netlist`.

        Raises
        ------
        CircuitError
            With a message naming the component, node or probe at fault.

        Notes
        -----
        The netlist is remembered until the circuit changes (its name, ground, the
        components in its list -- frozen, so compared by identity -- or its probes),
        so that repeated simulations of one circuit compile it once (~1 ms of an R1
        run of 17 ms at dt = 50 us).
        """
        key = (self.name, self.ground, tuple(self.components), tuple(self.probes))
        memo = self.__dict__.get("_compiled")
        if memo is not None:
            k = memo[0]
            if (k[0] == key[0] and k[1] == key[1] and k[3] == key[3] and len(k[2]) == len(key[2])
                    and all(a is b for a, b in zip(k[2], key[2]))):
                return memo[1]
        net = Netlist.from_circuit(self)
        self._compiled = (key, net)
        return net


def parse_probe(text):
    """Parse ``"V(a)"``, ``"V(a,b)"`` or ``"I(name)"`` into (kind, args)."""
    t = text.replace(" ", "")
    if len(t) < 4 or t[1] != "(" or t[-1] != ")" or t[0].upper() not in "VI":
        raise CircuitError(f"probe {text!r}: expected V(node), V(node1,node2) or I(element)")
    args = tuple(a for a in t[2:-1].split(","))
    if any(not a for a in args) or not 1 <= len(args) <= (2 if t[0].upper() == "V" else 1):
        raise CircuitError(f"probe {text!r}: expected V(node), V(node1,node2) or I(element)")
    return t[0].upper(), args


@dataclass
class Netlist:
    """Validated, expanded and indexed circuit (input of the state-space compiler).

    Attributes
    ----------
    name : str
    nodes : list of str
        Node names; index 0 is ground.
    prims : list of Primitive
        All primitive elements.
    inductors, capacitors, sources, devices, resistors : list of int
        Indices into ``prims`` by role. The state vector is
        ``[inductor currents..., capacitor voltages...]`` in this order.
    gates : list of str
        Gate signal names (index = gate number in the kernel).
    signals : list of str
        Control-signal names that drive sources.
    probes : list of str
    """

    name: str
    ground: str
    nodes: list
    node_index: dict
    prims: list
    components: list
    inductors: list = field(default_factory=list)
    capacitors: list = field(default_factory=list)
    sources: list = field(default_factory=list)
    devices: list = field(default_factory=list)
    resistors: list = field(default_factory=list)
    gates: list = field(default_factory=list)
    signals: list = field(default_factory=list)
    probes: list = field(default_factory=list)

    @property
    def n_states(self):
        return len(self.inductors) + len(self.capacitors)

    def state_names(self):
        return [f"I({self.prims[k].name})" for k in self.inductors] + [f"V({self.prims[k].name})" for k in self.capacitors]

    def prim_by_name(self, name):
        for k, p in enumerate(self.prims):
            if p.name == name:
                return k
        return -1

    # ------------------------------------------------------------------ build
    @classmethod
    def from_circuit(cls, circuit):
        names = set()
        prims: list[Primitive] = []
        for comp in circuit.components:
            if comp.name in names:
                raise CircuitError(f"duplicate component name {comp.name!r}")
            names.add(comp.name)
        # a component's internal nodes (a capacitor's "C1:esr", a machine's "M:a") are its
        # own: another component on a node of that name would be joined to it silently
        outer = {}
        for comp in circuit.components:
            for n in comp.nodes():
                outer.setdefault(n, comp.name)
        expanded = [(comp, comp.primitives()) for comp in circuit.components]
        for comp, cprims in expanded:
            own = set(comp.nodes())
            for p in cprims:
                for n in (p.n1, p.n2):
                    if n not in own and n in outer:
                        raise CircuitError(f"node {n!r} of {outer[n]!r} is an internal node of component "
                                           f"{comp.name!r}: rename it")
        prim_names = set()
        for comp, cprims in expanded:
            for p in cprims:
                if p.name in prim_names or (p.name in names and p.parent != p.name):
                    raise CircuitError(f"duplicate element name {p.name!r} (from component {comp.name!r})")
                prim_names.add(p.name)
                prims.append(p)
        if not prims:
            raise CircuitError(f"circuit {circuit.name!r} has no components")

        ground = circuit.ground
        node_set = {}
        for p in prims:
            for n in (p.n1, p.n2):
                node_set.setdefault(n, 0)
                node_set[n] += 1
            if p.n1 == p.n2:
                raise CircuitError(f"{p.parent}: element {p.name} has both terminals on node {p.n1!r}")
        if ground not in node_set:
            raise CircuitError(f"circuit {circuit.name!r}: no ground node {ground!r} (connect something to it)")
        for n, count in node_set.items():
            if count < 2:
                culprit = next(p for p in prims if n in (p.n1, p.n2))
                raise CircuitError(f"node {n!r} has a single connection ({culprit.parent}): it carries no current")

        nodes = [ground] + sorted(n for n in node_set if n != ground)
        node_index = {n: i for i, n in enumerate(nodes)}
        net = cls(
            name=circuit.name,
            ground=ground,
            nodes=nodes,
            node_index=node_index,
            prims=prims,
            components=list(circuit.components),
        )
        gates = []
        signals = []
        for k, p in enumerate(prims):
            {"R": net.resistors, "L": net.inductors, "C": net.capacitors, "V": net.sources, "I": net.sources}.get(
                p.kind, net.devices
            ).append(k)
            if p.gate and p.gate not in gates:
                gates.append(p.gate)
            if p.waveform == "signal" and p.kind in "VI" and p.signal not in signals:
                signals.append(p.signal)
            if p.speed_signal and p.speed_signal not in signals:
                signals.append(p.speed_signal)
        if len(net.devices) > 62:
            raise CircuitError(f"circuit {circuit.name!r}: {len(net.devices)} switching devices, at most 62 supported")
        net.gates = gates
        net.signals = signals
        net._check_topology()
        for pr in circuit.probes:
            net.check_probe(pr)
            if pr not in net.probes:
                net.probes.append(pr)
        return net

    def _idx(self, p):
        return self.node_index[p.n1], self.node_index[p.n2]

    def _check_topology(self):
        nn = len(self.nodes)
        # 1. connected to ground at all
        uf = _UnionFind(nn)
        for p in self.prims:
            uf.union(*self._idx(p))
        g = uf.find(0)
        lost = [n for i, n in enumerate(self.nodes) if uf.find(i) != g]
        if lost:
            raise CircuitError(
                f"nodes {lost[:6]} are not connected to ground {self.ground!r}: their potential is undefined "
                "(connect one of them to ground)"
            )
        # 2. loops of voltage sources and capacitors
        uf = _UnionFind(nn)
        adj = {}
        for k, p in enumerate(self.prims):
            if p.kind in ("V", "C"):
                a, b = self._idx(p)
                if not uf.union(a, b):
                    loop = self._path(adj, a, b) + [p.name]
                    raise CircuitError(
                        f"loop of voltage sources/capacitors: {', '.join(loop)} "
                        "(their voltages would be forced; add a resistance or merge capacitors)"
                    )
                adj.setdefault(a, []).append((b, p.name))
                adj.setdefault(b, []).append((a, p.name))
        # 3. cutsets of current sources (and inductors)
        uf = _UnionFind(nn)
        for p in self.prims:
            if p.kind not in ("I", "L"):
                uf.union(*self._idx(p))
        g = uf.find(0)
        for p in self.prims:
            if p.kind != "I":
                continue
            a, b = self._idx(p)
            for end in (a, b):
                r = uf.find(end)
                if r != g:
                    group = [self.nodes[i] for i in range(nn) if uf.find(i) == r]
                    raise CircuitError(
                        f"current source {p.name} is in a cutset of current sources/inductors "
                        f"(nodes {group[:6]} connect to the rest only through them): its current has no free path"
                    )

    @staticmethod
    def _path(adj, a, b):
        # BFS through the existing V/C forest from a to b; returns element names.
        prev = {a: None}
        queue = [a]
        while queue:
            n = queue.pop(0)
            if n == b:
                break
            for m, name in adj.get(n, []):
                if m not in prev:
                    prev[m] = (n, name)
                    queue.append(m)
        out = []
        n = b
        while prev.get(n):
            n, name = prev[n]
            out.append(name)
        return out

    def check_probe(self, text):
        kind, args = parse_probe(text)
        if kind == "V":
            for a in args:
                if a not in self.node_index:
                    raise CircuitError(f"probe {text!r}: unknown node {a!r}")
        else:
            if self.resolve_element(args[0]) < 0:
                raise CircuitError(f"probe {text!r}: unknown element {args[0]!r}")
        return kind, args

    def resolve_element(self, name):
        """Index of the primitive carrying the current of ``name`` (-1 if unknown)."""
        k = self.prim_by_name(name)
        if k >= 0:
            return k
        # A capacitor with ESR: its current is that of the capacitor primitive.
        return -1
