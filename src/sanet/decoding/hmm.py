"""Sequence decoding: per-frame head probabilities -> a consistent state-action trajectory.

A hidden Markov model over the joint state ``s = (cell, heading, action)`` of one expert
track. The network's per-head posteriors are the evidence: the emission score of ``s``
at frame ``t`` is ``evidence_power * sum_h [log p_h(s_h | frame t) - prior_weight * log
prior_h(s_h)]`` (posteriors turned into scaled likelihoods, as in hybrid HMM/ANN
recognisers, and tempered: an overfitted network is overconfident on new episodes). The
transition model factorises the task's structure::

    P(s_t | s_t-1) = P(a_t | a_t-1, dwell_t-1) * P(theta_t | theta_t-1, a_t) * P(cell_t - cell_t-1 | theta_t-1, a_t)

with the cell change restricted to the neighbourhood ``{-1, 0, 1}^ndim`` (a cell moves
only to itself or a neighbour between frames) and the probabilities counted on the
training label sequences at the data's frame rate, so "the heading changes only by a
turn" and "the action agrees with the state change" are learnt from the labels' own
definition rather than written in by hand, and the same code serves the patrol and the
manipulation task. Combinations the training labels never show back off to tables
pooled over the previous heading (the chance that the heading stays, per action; the
cell moves, per action), so an unseen (heading, action) pair still keeps its heading.
``dwell`` counts the frames since the heading last changed (see :class:`HMMDecoder`); the
action table per dwell (``DecoderConfig.dwell_actions``) lets a turn go on after its
heading has changed where a pooled table would end it (on the patrol development set
Viterbi found 8-9 points more of each turn direction's frames, the posterior 3-6).

* :meth:`HMMDecoder.viterbi`: the MAP trajectory of a whole track (offline). A planar
  task's heading then changes at the counted point of each decoded turn (see
  :func:`place_turn_flips`): a first-order chain cannot count how far into a turn it is,
  and during a turn the evidence of the heading is weak, so it flips anywhere in it.
* :meth:`HMMDecoder.marginals`: forward-backward posteriors per head (offline);
  :meth:`HMMDecoder.posterior` takes each frame's most probable class per head from them
  (the most frames right, not a path), its turns' heading changes placed as Viterbi's.
* :class:`OnlineDecoder`: fixed-lag smoothing for live use: each frame's labels are
  released ``lag`` frames later, from the forward messages and a backward pass over the
  last ``lag`` frames.

A model with a ``prev_action`` output gives each frame a second look at its action: the
next frame's sample reads the motion into it between a crop before and one after it, where
the frame's own sample sees it at the end of its crops; the decoder adds that evidence to the
frame's own (:meth:`HMMDecoder.with_next_look`, ``DecoderConfig.next_look``).

A task without a stop action (the arm) labels a still frame with the last motion's
action, which that frame's crops cannot show; a model with a moving head says how likely
each frame is still, and by that probability the frame keeps the action of the frame
before (:meth:`HMMDecoder.action_steps`) and its own action evidence counts for nothing
(:meth:`HMMDecoder.emissions`), so the chain carries the action through the pause.

Gaps in a track (frames where the expert was not seen) advance the chain by that many
transitions without evidence; a gap longer than ``max_gap`` starts a new segment.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any

import numpy as np

from sanet import heads as aux_heads
from sanet.tasks.spec import TaskSpec

NEG = -1e9  # log of "impossible" (finite, so that sums stay defined)


@dataclass(frozen=True)
class DecoderConfig:
    """Smoothing of the counted transitions and the weight of the class priors.

    The reasons for the defaults, with what they gain on the development sets, are in
    ``docs/design/decoder.md``.

    Attributes:
        smoothing: pseudo-count added to every outcome of the pooled tables and priors.
        backoff: pseudo-counts with which each (heading, action) row is pulled toward
            the pooled table.
        prior_weight: how much of the training class prior is divided out of the
            network's posteriors (0 to 1; 1: scaled likelihoods, 0: posteriors as they are).
        unprior_heads: heads whose posteriors carry no training prior (trained with the
            logit-adjusted loss): none is divided out of them, whatever ``prior_weight``.
        head_prior_weight: ``prior_weight`` of single heads (head -> weight in [0, 1]);
            the heads not named take ``prior_weight`` (see :meth:`weight`). A training with
            the plain loss sets the patrol's rows across the hallway, ``Y``, to 1 (see
            :func:`sanet.training.fit.fit_decoder`). Decoder files without it read back
            with none.
        start_prior: the power (0 to 1) of the training class priors in a track's first
            frame: 0 (the default) makes every state equally likely, 1 takes the class
            frequencies of all training frames. Decoder files without it read back with 1.
        floor: smallest probability any head's posterior is taken to be (no log 0).
        max_gap: longest run of missing frames bridged by the chain.
        max_dwell: the most frames between heading changes the decoder enforces (see
            :class:`HMMDecoder`); the training labels' own minimum is used when smaller.
        place_flips: in offline decoding (Viterbi and posterior), move the heading change
            of every decoded one-class turn to the frame the training labels put it at for
            a turn of that length (:func:`place_turn_flips`).
        turn_direction: in offline decoding, before the flips are placed, give every run of
            decoded turn frames whose headings before and after are seen and one step apart
            the direction of that step (:func:`turn_direction_runs`), so that a run's
            action agrees with its heading's turn (the posterior mode takes each head's
            marginal on its own). Decoder files without it read back with False.
        still_theta: the weight (0 to 1) of the heading evidence of a frame whose action is
            ``stop``, taken from the network's action posterior: the heading evidence is
            multiplied by ``1 - p_stop + p_stop * still_theta``. Below 1, the heading the
            robot had when it stopped carries through the stop unless the evidence is
            strong; 1 weighs every frame's evidence in full. Tasks with a stop action only;
            decoder files without it read back with 1.
        evidence_power: the power (above 0, at most 1) of every head's evidence (its log
            posterior, the prior divided out) against the chain's transitions: 1 takes the
            network's posteriors at face value, lower values give the chain more say.
            Decoder files without it read back with 1.
        next_look: the weight (0 to 2) of the second look at a frame's action: a model
            with a ``prev_action`` output reads, in the sample of frame ``t+1``, the action
            of frame ``t`` (the motion between its first two crops); that evidence is added
            to frame ``t``'s own, offline and in :class:`OnlineDecoder` when ``t+1`` arrives
            while ``t`` is still held (a lag of 1 or more). 0: not used; 1: the two looks
            weigh the same; a frame without a sample at ``t+1`` has its own look only.
            Decoder files without it read back with 1; a model without the output decodes
            with its own look only, whatever the weight.
        turn_sense: decode a planar task's track as a mixture of chains, one that turns
            both ways and one per turn action that turns only that way, each weighted by
            its share of the training tracks (``TransitionModel.turn_senses``) and by how
            well it explains the whole track: a turn whose heading change the track does
            not show (at its first or last frame) takes the sense of the track's other
            turns. The posterior mixes the chains' marginals by those weights, Viterbi takes
            the best chain's path. A training set whose tracks turn both ways counts a large
            share for the mixed chain, which then decodes as one chain does; decoder files
            without the counts decode with one chain (False: one chain).
        dwell_actions: count the action transitions per dwell (frames since the heading
            last changed, as the chain's dwell counter sees it), each dwell's rows backed
            off to the pooled table with ``backoff``: a turn whose heading has just changed
            goes on turning instead of the pooled table's odds (False: one pooled table).
    """

    smoothing: float = 0.5
    backoff: float = 2.0
    prior_weight: float = 0.5
    unprior_heads: tuple[str, ...] = ()
    head_prior_weight: dict[str, float] = field(default_factory=dict)
    start_prior: float = 0.0
    floor: float = 1e-4
    max_gap: int = 6
    max_dwell: int = 4
    place_flips: bool = True
    turn_direction: bool = True
    dwell_actions: bool = True
    still_theta: float = 0.25
    evidence_power: float = 0.7
    next_look: float = 1.0
    turn_sense: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "unprior_heads", tuple(self.unprior_heads))
        if not isinstance(self.head_prior_weight, dict) or not all(
            isinstance(h, str) and isinstance(w, (int, float)) and 0 <= w <= 1
            for h, w in self.head_prior_weight.items()
        ):
            raise ValueError(
                "head_prior_weight must map head names to weights in [0, 1], got "
                f"{self.head_prior_weight!r}"
            )
        object.__setattr__(
            self, "head_prior_weight", {h: float(w) for h, w in self.head_prior_weight.items()}
        )
        if self.smoothing <= 0 or self.backoff <= 0:
            raise ValueError("smoothing and backoff must be positive")
        if not 0 <= self.prior_weight <= 1 or not 0 < self.floor < 0.1:
            raise ValueError("prior_weight in [0, 1] and floor in (0, 0.1) needed")
        if not 0 <= self.start_prior <= 1:
            raise ValueError(f"start_prior must be in [0, 1], got {self.start_prior}")
        if not 0 <= self.still_theta <= 1:
            raise ValueError(f"still_theta must be in [0, 1], got {self.still_theta}")
        if not 0 <= self.next_look <= 2:
            raise ValueError(f"next_look must be in [0, 2], got {self.next_look}")
        if not 0 < self.evidence_power <= 1:
            raise ValueError(f"evidence_power must be in (0, 1], got {self.evidence_power}")
        if self.max_gap < 1 or self.max_dwell < 1:
            raise ValueError(
                f"max_gap and max_dwell must be >= 1, got {self.max_gap}, {self.max_dwell}"
            )

    def weight(self, head: str) -> float:
        """How much of ``head``'s training prior the decoder divides out of its posteriors."""
        if head in self.unprior_heads:
            return 0.0
        return self.head_prior_weight.get(head, self.prior_weight)


@dataclass
class TransitionModel:
    """Counted transition tables of one task at one frame rate (log probabilities).

    ``log_action[a, a']``, or ``log_action[dwell, 1, a, a']`` per dwell (it broadcasts over
    the heading axis of the chain's scores); ``log_heading[theta, a', theta']``;
    ``log_move[theta, a', k]`` over the neighbourhood offsets ``moves[k]``;
    ``log_prior[head]`` the training class frequencies.
    """

    task: dict[str, Any]
    fps: float
    moves: list[list[int]]
    log_action: np.ndarray
    log_heading: np.ndarray
    log_move: np.ndarray
    log_prior: dict[str, np.ndarray]
    config: DecoderConfig = field(default_factory=DecoderConfig)
    transitions_counted: int = 0
    min_dwell: int = 1  # fewest frames between two heading changes in the training labels
    # turn length (frames) -> counts of the heading change's offset in the turn (planar)
    turn_flips: dict[int, list[int]] = field(default_factory=dict)
    # training tracks with turns that turn both ways, then only by each turn action (planar)
    turn_senses: list[int] = field(default_factory=list)

    @property
    def spec(self) -> TaskSpec:
        return TaskSpec.from_dict(self.task)

    # -- estimation -------------------------------------------------------------------
    @classmethod
    def fit(
        cls,
        task: TaskSpec,
        sequences: list[dict[str, np.ndarray]],
        fps: float,
        config: DecoderConfig | None = None,
    ) -> TransitionModel:
        """Count transitions on label sequences (head -> ``(T,)`` classes, and ``frame``)."""
        config = config or DecoderConfig()
        coords = [a.upper() for a in task.axes]
        nt, na = len(task.orientations), len(task.actions)
        moves = [list(m) for m in itertools.product((-1, 0, 1), repeat=task.ndim)]
        move_index = {tuple(m): k for k, m in enumerate(moves)}
        s = config.smoothing
        c_action = np.full((na, na), s)
        c_heading = np.zeros((nt, na, nt))
        c_move = np.zeros((nt, na, len(moves)))
        sizes = task.head_sizes()
        c_prior = {h: np.full(sizes[h], s) for h in (*coords, "theta", "action")}
        n = 0
        dwell = config.max_dwell
        for seq in sequences:  # the fewest frames between two heading changes
            frames = np.asarray(seq["frame"])
            flips = frames[1:][np.diff(np.asarray(seq["theta"])) != 0]
            if len(flips) > 1:
                dwell = min(dwell, int(np.diff(flips).min()))
        dwell = max(1, dwell)
        c_dwell = np.zeros((dwell, na, na))  # (dwell at t-1, a, a')
        turns = turn_actions(task)
        flip_counts: dict[int, list[int]] = {}
        senses = [0] * (1 + len(turns)) if turns else []
        for seq in sequences:
            used = [a for a in turns if np.any(np.asarray(seq["action"]) == a)]
            if used:
                senses[0 if len(used) > 1 else 1 + turns.index(used[0])] += 1
            for start, stop, at in turn_runs(seq["action"], seq["theta"], seq["frame"], turns):
                if at is not None:
                    counts = flip_counts.setdefault(stop - start, [0] * (stop - start))
                    counts[at] += 1
            frames = np.asarray(seq["frame"])
            for h in c_prior:
                np.add.at(c_prior[h], np.asarray(seq[h]), 1)
            ages = dwell_ages(frames, seq["theta"], dwell)
            for i in np.flatnonzero(np.diff(frames) == 1):
                a0, a1 = int(seq["action"][i]), int(seq["action"][i + 1])
                t0, t1 = int(seq["theta"][i]), int(seq["theta"][i + 1])
                d = tuple(int(seq[c][i + 1]) - int(seq[c][i]) for c in coords)
                c_action[a0, a1] += 1
                c_dwell[ages[i], a0, a1] += 1
                c_heading[t0, a1, t1] += 1
                if d in move_index:
                    c_move[t0, a1, move_index[d]] += 1
                n += 1

        def norm(c: np.ndarray) -> np.ndarray:
            return c / c.sum(-1, keepdims=True)

        # back-off tables pooled over the previous heading. A planar task's headings form a
        # circle: the back-off is the pooled distribution of the change in class steps
        # (a 90-degree turn is one step, so a jump to the opposite heading stays unlikely);
        # other tasks' orientation classes have no order: stay versus any other.
        if task.motion_model.heading:
            rel = np.zeros((na, nt))  # (a', steps counter-clockwise)
            for t0 in range(nt):
                for t1 in range(nt):
                    rel[:, (t1 - t0) % nt] += c_heading[t0, :, t1]
            rel = norm(rel + s)
            steps = (np.arange(nt)[None, :] - np.arange(nt)[:, None]) % nt  # (theta, theta')
            back_heading = np.transpose(rel[:, steps], (1, 0, 2))  # (theta, a', theta')
        else:
            eye = np.eye(nt, dtype=bool)
            stay = (
                c_heading[np.broadcast_to(eye[:, None, :], c_heading.shape)].reshape(nt, na).sum(0)
                + s
            ) / (c_heading.sum((0, 2)) + 2 * s)
            other = (1 - stay) / max(1, nt - 1)
            back_heading = np.where(eye[:, None, :], stay[None, :, None], other[None, :, None])
        back_move = norm(c_move.sum(0) + s)[None]  # (1, na, moves)
        k = config.backoff
        heading = (c_heading + k * back_heading) / (c_heading.sum(-1, keepdims=True) + k)
        move = (c_move + k * back_move) / (c_move.sum(-1, keepdims=True) + k)

        action = norm(c_action)
        if config.dwell_actions and dwell > 1:
            action = (c_dwell + k * action) / (c_dwell.sum(-1, keepdims=True) + k)
            action = action[:, None]  # (dwell, 1, a, a'): broadcast over the heading axis
        return cls(
            task=task.to_dict(),
            fps=float(fps),
            moves=moves,
            log_action=np.log(action),
            log_heading=np.log(heading),
            log_move=np.log(move),
            log_prior={h: np.log(norm(v)) for h, v in c_prior.items()},
            config=config,
            transitions_counted=n,
            min_dwell=dwell,
            turn_flips=dict(sorted(flip_counts.items())),
            turn_senses=senses,
        )

    #: settings the counted tables were made with: changing them needs a refit
    FIT_SETTINGS = ("smoothing", "backoff", "max_dwell", "dwell_actions")

    def with_settings(self, **changes: Any) -> TransitionModel:
        """The same counted tables decoded with other :class:`DecoderConfig` settings (e.g.
        ``evidence_power``, ``next_look``: how ``sanet evaluate --decoder-set`` measures a
        setting without retraining). Settings the tables were counted with are refused."""
        known = {f.name for f in fields(DecoderConfig)}
        unknown = sorted(set(changes) - known)
        if unknown:
            raise ValueError(f"unknown decoder settings {unknown}; known: {sorted(known)}")
        fixed = sorted(set(changes) & set(self.FIT_SETTINGS))
        if fixed:
            raise ValueError(
                f"decoder settings {fixed} were used to count the transition tables; "
                "changing them needs a refit (retrain, or fit a TransitionModel anew)"
            )
        return replace(self, config=replace(self.config, **changes))

    def flip_offset(self, length: int) -> int:
        """Where in a turn of ``length`` frames the heading changes: the offset the training
        labels show most often, else the middle (the labels flip at 45 degrees)."""
        counts = self.turn_flips.get(length)
        return int(np.argmax(counts)) if counts else length // 2

    # -- (de)serialisation --------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        return {
            "task": self.task,
            "fps": self.fps,
            "moves": self.moves,
            "log_action": self.log_action.tolist(),
            "log_heading": self.log_heading.tolist(),
            "log_move": self.log_move.tolist(),
            "log_prior": {h: v.tolist() for h, v in self.log_prior.items()},
            "config": asdict(self.config),
            "transitions_counted": self.transitions_counted,
            "min_dwell": self.min_dwell,
            "turn_flips": {str(k): v for k, v in self.turn_flips.items()},
            "turn_senses": list(self.turn_senses),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TransitionModel:
        try:
            return cls(
                task=d["task"],
                fps=float(d["fps"]),
                moves=[list(m) for m in d["moves"]],
                log_action=np.asarray(d["log_action"]),
                log_heading=np.asarray(d["log_heading"]),
                log_move=np.asarray(d["log_move"]),
                log_prior={h: np.asarray(v) for h, v in d["log_prior"].items()},
                # written before start_prior, turn_direction, still_theta and
                # evidence_power existed: as they decoded
                config=DecoderConfig(
                    **{
                        "start_prior": 1.0,
                        "turn_direction": False,
                        "still_theta": 1.0,
                        "evidence_power": 1.0,
                        **d.get("config", {}),
                    }
                ),
                transitions_counted=int(d.get("transitions_counted", 0)),
                min_dwell=int(d.get("min_dwell", 1)),
                # written before flips were counted: the middle of every turn
                turn_flips={int(k): list(v) for k, v in d.get("turn_flips", {}).items()},
                # written before the senses were counted: one chain, as they decoded
                turn_senses=[int(v) for v in d.get("turn_senses", [])],
            )
        except (KeyError, TypeError, ValueError) as e:
            raise ValueError(f"invalid decoder file: {e}") from None


class HMMDecoder:
    """Decodes one track at a time with a :class:`TransitionModel` (see module docstring).

    The hidden state is ``(cell, dwell, heading, action)``, an array of shape
    ``(*grid, D, n_theta, n_action)``. ``dwell`` counts the frames since the heading last
    changed, saturating at ``D - 1`` with ``D = min_dwell`` of the training labels: the
    heading may change only from a saturated dwell. A robot turning 90 degrees in 1-2 s
    at 3 Hz changes its heading class once in 3-6 frames, so a path that flips the heading
    in consecutive frames (three left turns instead of one right turn, say) is impossible.
    """

    def __init__(self, model: TransitionModel) -> None:
        self.model = model
        task = model.spec
        self.task = task
        self.coords = [a.upper() for a in task.axes]
        self.nd = task.ndim
        self.dwell = max(1, model.min_dwell)
        self.nt, self.na = len(task.orientations), len(task.actions)
        self.shape = (*task.grid_shape, self.dwell, self.nt, self.na)
        if model.log_action.ndim == 4 and model.log_action.shape[0] != self.dwell:
            raise ValueError(
                f"decoder's action table counts {model.log_action.shape[0]} dwells, its "
                f"min_dwell is {self.dwell}: refit it rather than edit min_dwell"
            )
        # axis of each head in ``shape`` (the dwell axis, nd, is no head)
        self.axes = {
            **{h: i for i, h in enumerate(self.coords)},
            "theta": self.nd + 1,
            "action": self.nd + 2,
        }
        self.off_diag = ~np.eye(self.nt, dtype=bool)  # (theta, theta')
        self.turns = turn_actions(task)
        self.stop = task.actions.index(task.stop_action) if task.stop_action else None
        self.chains = self._sense_chains()
        self._lin: tuple[np.ndarray, ...] | None = None  # see _tables
        self._slices: dict[str, list] = {}  # see _move_slices

    def _sense_chains(self) -> list[tuple[float, np.ndarray]]:
        """``(log prior, emission mask)`` of each chain a track is decoded with (see
        ``DecoderConfig.turn_sense``; a chain's emissions are ``em + mask``): the chain that
        turns both ways (a mask of zeros), then one per turn action whose mask rules the
        other turns out; that first chain alone if off or unknown."""
        m = self.model
        shape = [1] * len(self.shape)
        shape[self.axes["action"]] = self.na
        both = np.zeros(shape)
        if not (m.config.turn_sense and self.turns and len(m.turn_senses) == 1 + len(self.turns)):
            return [(0.0, both)]
        counts = np.asarray(m.turn_senses, np.float64) + m.config.smoothing
        logp = np.log(counts / counts.sum())
        chains = [(float(logp[0]), both)]
        for k, a in enumerate(self.turns):
            mask = np.zeros(self.na)
            mask[[b for b in self.turns if b != a]] = NEG
            chains.append((float(logp[1 + k]), mask.reshape(shape)))
        return chains

    @staticmethod
    def chain_weights(scores: list[float]) -> np.ndarray:
        """Posterior weights of the chains from their log prior + log likelihood."""
        s = np.asarray(scores, np.float64)
        return np.exp(s - _lse(s))

    # -- pieces -------------------------------------------------------------------------
    def emissions(self, probs: dict[str, np.ndarray]) -> np.ndarray:
        """``(T, *shape)`` emission scores from per-head probabilities ``head -> (T, n)``
        (size 1 on the dwell axis: the evidence says nothing about it). With ``moving``
        ``(T, 2)`` (still, moving) and a task without a stop action, each frame's action
        evidence is mixed with none by the probability that the frame is still."""
        cfg = self.model.config
        t_len = len(probs[self.coords[0]])
        shape = list(self.shape)
        shape[self.nd] = 1
        out = np.zeros((t_len, *shape))
        for h, axis in self.axes.items():
            p = np.asarray(probs[h], np.float64)
            w = cfg.weight(h)
            if h == "action" and "moving" in probs and self.task.stop_action is None:
                # still since t-1: the label is the last motion's, which this frame's crops
                # cannot show, so its evidence is none (a flat scaled likelihood), weighted
                # by the probability that the frame is still
                m = np.asarray(probs["moving"], np.float64)[:, 1:2]
                flat = np.exp(w * self.model.log_prior[h])
                p = m * p + (1 - m) * flat / flat.sum()
            lp = np.log(np.clip(p, cfg.floor, 1.0))
            lp = cfg.evidence_power * (lp - w * self.model.log_prior[h])
            if h == "theta" and cfg.still_theta < 1 and self.task.stop_action is not None:
                # a robot standing still shows the same heading cues frame after frame: the
                # frames are one look, not independent evidence (see DecoderConfig)
                q = np.asarray(probs["action"], np.float64)[:, [self.stop]]
                lp = lp * ((1 - q) + q * cfg.still_theta)
            view = [t_len] + [1] * len(shape)
            view[axis + 1] = lp.shape[1]
            out += lp.reshape(view)
        if "action_next" in probs:  # the look from frame t+1's sample
            out += self.next_look_term(probs["action_next"])
        return out

    def next_look_term(self, action_next: np.ndarray) -> np.ndarray:
        """``(T, *shape)``-broadcastable emission term of the second look at the action
        (``action_next`` ``(T, n_action)``, see :meth:`with_next_look`)."""
        cfg = self.model.config
        w = cfg.weight("action")
        lp = np.log(np.clip(np.asarray(action_next, np.float64), cfg.floor, 1.0))
        lp = cfg.evidence_power * cfg.next_look * (lp - w * self.model.log_prior["action"])
        view = [len(lp)] + [1] * len(self.shape)
        view[self.axes["action"] + 1] = lp.shape[1]
        return lp.reshape(view)

    def with_next_look(self, probs: dict[str, np.ndarray], frames: np.ndarray):
        """``probs`` plus ``action_next`` ``(T, n_action)``: each frame's action as the
        sample of the next frame read it (its ``prev_action``), where the track has that
        frame; elsewhere a flat scaled likelihood, which changes nothing."""
        if "prev_action" not in probs or self.model.config.next_look == 0:
            return probs
        frames = np.asarray(frames)
        w = self.model.config.weight("action")
        flat = np.exp(w * self.model.log_prior["action"])
        flat = flat / flat.sum()
        nxt = np.tile(flat, (len(frames), 1))
        has = np.flatnonzero(np.diff(frames) == 1)
        nxt[has] = np.asarray(probs["prev_action"], np.float64)[has + 1]
        return {**probs, "action_next": nxt}

    def _prior(self) -> np.ndarray:
        """Start: the training class priors to the power ``start_prior`` (0: flat), the dwell
        saturated (a change may come at once)."""
        out = np.full(self.shape, NEG)
        sat = np.zeros((*self.task.grid_shape, self.nt, self.na))
        for h, axis in self.axes.items():
            ax = axis if axis < self.nd else axis - 1
            view = [1] * sat.ndim
            view[ax] = len(self.model.log_prior[h])
            sat = sat + self.model.config.start_prior * self.model.log_prior[h].reshape(view)
        out[(slice(None),) * self.nd + (self.dwell - 1,)] = sat
        return out

    def _shift(self, x: np.ndarray, d: list[int], forward: bool) -> np.ndarray:
        """``y[c] = x[c - d]`` (forward) or ``x[c + d]`` (backward) on the cell axes; NEG outside."""
        y = np.full_like(x, NEG)
        src, dst = [], []
        for ax, off in enumerate(d):
            off = off if forward else -off
            n = x.shape[ax]
            if off >= 0:
                src.append(slice(0, n - off))
                dst.append(slice(off, n))
            else:
                src.append(slice(-off, n))
                dst.append(slice(0, n + off))
        y[tuple(dst)] = x[tuple(src)]
        return y

    def _k(self, x: np.ndarray, k: int) -> np.ndarray:
        return x[(slice(None),) * self.nd + (k,)]

    def step(self, prev: np.ndarray, reduce: str, log_action: np.ndarray | None = None):
        """One transition of log scores ``prev``: ``"max"`` (max-product, with the
        back-pointers (action, move, heading)) or ``"sum"`` (sum-product, no pointers);
        ``log_action``: this step's action table instead of the counted one (see
        :meth:`action_steps`)."""
        if reduce == "sum":
            return self.forward_step(prev, log_action), None
        m = self.model
        nd, D = self.nd, self.dwell
        # 1. a -> a': (..., theta, a, 1) + (a, a')
        s1 = prev[..., :, None] + (m.log_action if log_action is None else log_action)
        ptr_a = np.argmax(s1, axis=-2)
        s1 = np.max(s1, axis=-2)  # (cells, D, theta, a')
        # 2. cell move, given the previous heading and a'
        cands = np.stack(
            [self._shift(s1, d, True) + m.log_move[:, :, k] for k, d in enumerate(m.moves)]
        )
        ptr_m = np.argmax(cands, axis=0)
        s2 = np.max(cands, axis=0)  # (cells', D, theta, a')
        # 3. heading and dwell: flips only from a saturated dwell, to dwell 0
        H = m.log_heading  # (theta, a', theta')
        sat = self._k(s2, D - 1)[..., None] + H  # (cells', theta, a', theta')
        stay_h = np.swapaxes(np.diagonal(H, axis1=0, axis2=2), 0, 1)  # (theta, a')
        new = np.full_like(s2, NEG)
        ptr_t = np.zeros(s2.shape, np.int64)  # prev (dwell * nt + theta)
        theta = np.arange(self.nt)[:, None]  # (theta, 1): the heading kept by a stay
        if D == 1:  # no dwell constraint: every heading change allowed
            flip = np.moveaxis(sat, nd, -1)  # (cells', a', theta', theta)
            new[..., 0, :, :] = np.swapaxes(np.max(flip, axis=-1), -1, -2)
            ptr_t[..., 0, :, :] = np.swapaxes(np.argmax(flip, axis=-1), -1, -2)
            return new, (ptr_a, ptr_m, ptr_t)
        flip = np.where(self.off_diag[:, None, :], sat, NEG)  # no stay among the flips
        flip = np.moveaxis(flip, nd, -1)  # (cells', a', theta', theta_prev)
        new[(slice(None),) * nd + (0,)] = np.swapaxes(np.max(flip, axis=-1), -1, -2)
        ptr_t[(slice(None),) * nd + (0,)] = (D - 1) * self.nt + np.swapaxes(
            np.argmax(flip, axis=-1), -1, -2
        )
        for j in range(1, D - 1):  # forced stays while the dwell grows
            new[(slice(None),) * nd + (j,)] = self._k(s2, j - 1)
            ptr_t[(slice(None),) * nd + (j,)] = (j - 1) * self.nt + theta
        grow = self._k(s2, D - 2)  # reaching saturation (a forced stay)
        keep = self._k(s2, D - 1) + stay_h  # staying saturated (a stay the table allows)
        new[(slice(None),) * nd + (D - 1,)] = np.maximum(grow, keep)
        ptr_t[(slice(None),) * nd + (D - 1,)] = np.where(
            keep > grow, (D - 1) * self.nt + theta, (D - 2) * self.nt + theta
        )
        return new, (ptr_a, ptr_m, ptr_t)

    # -- sum-product in linear space ----------------------------------------------------
    # Forward-backward and the online decoder pass log messages; inside a step a message
    # is scaled by its maximum and advanced as probabilities: the action and heading
    # factors are small matrix products and the cell move one multiply-add per neighbour
    # offset, with no log-sum-exp over stacked candidates.
    def _tables(self, log_action: np.ndarray | None) -> tuple[np.ndarray, ...]:
        """The transition's factors as probabilities: actions ``(a, a')`` or per dwell
        ``(D, a, a')``, moves ``(k, theta, a')``, heading changes ``(theta, a', theta')``
        (the stays left out where a dwell counter rules them) and stays ``(theta, a')``."""
        if self._lin is None:
            m = self.model
            heading = np.exp(m.log_heading)
            stay = np.swapaxes(np.diagonal(heading, axis1=0, axis2=2), 0, 1).copy()
            flip = heading if self.dwell == 1 else heading * self.off_diag[:, None, :]
            moves = np.moveaxis(np.exp(m.log_move), -1, 0).copy()
            self._lin = (_linear_actions(m.log_action), moves, flip, stay)
        if log_action is None:
            return self._lin
        return (_linear_actions(log_action), *self._lin[1:])

    def _move_slices(self, forward: bool) -> list[tuple[tuple[slice, ...], tuple[slice, ...]]]:
        """Per neighbour offset ``d``, the (source, destination) cell slices of ``y[c] +=
        x[c - d]`` (forward) or ``y[c] += x[c + d]`` (backward); nothing from outside."""
        key = "fwd" if forward else "bwd"
        if key not in self._slices:
            n, pairs = self.task.grid_shape, []
            for d in self.model.moves:
                offs = [off if forward else -off for off in d]
                src = tuple(slice(max(0, -o), n[a] - max(0, o)) for a, o in enumerate(offs))
                dst = tuple(slice(max(0, o), n[a] - max(0, -o)) for a, o in enumerate(offs))
                pairs.append((src, dst))
            self._slices[key] = pairs
        return self._slices[key]

    def _move_sum(self, x: np.ndarray, forward: bool, moves: np.ndarray) -> np.ndarray:
        """``sum_k shift(x, d_k) * moves[k]`` over the neighbour offsets (see
        :meth:`_move_slices`), ``moves`` ``(k, theta, a')``."""
        y = np.zeros_like(x)
        for (src, dst), mk in zip(self._move_slices(forward), moves, strict=True):
            y[dst] += x[src] * mk
        return y

    def forward_step(self, prev: np.ndarray, log_action: np.ndarray | None = None) -> np.ndarray:
        """Forward message: log scores at t-1 -> at t, before t's evidence (sum-product)."""
        act, moves, flip, stay = self._tables(log_action)
        nd, D = self.nd, self.dwell
        top = float(prev.max())
        p = np.exp(prev - top)  # (cells, D, theta, a)
        s1 = p @ act  # a -> a' (per dwell: batched over the dwell axis)
        s2 = self._move_sum(s1, True, moves)  # (cells', D, theta, a')
        new = np.empty_like(s2)
        sat = self._k(s2, D - 1)  # (cells', theta, a')
        new[(slice(None),) * nd + (0,)] = np.einsum("...ta,tau->...ua", sat, flip)
        if D > 1:
            for j in range(1, D - 1):  # forced stays while the dwell grows
                new[(slice(None),) * nd + (j,)] = self._k(s2, j - 1)
            new[(slice(None),) * nd + (D - 1,)] = self._k(s2, D - 2) + sat * stay
        return _log(new) + top

    def back_step(self, nxt: np.ndarray, log_action: np.ndarray | None = None) -> np.ndarray:
        """Backward message: ``nxt`` = emission + beta at t -> beta at t-1 (sum-product)."""
        act, moves, flip, stay = self._tables(log_action)
        nd, D = self.nd, self.dwell
        top = float(nxt.max())
        q = np.exp(nxt - top)  # (cells', D, theta', a')
        b2 = np.empty_like(q)
        to_flip = np.einsum("...ua,tau->...ta", self._k(q, 0), flip)  # (cells', theta, a')
        if D == 1:
            b2[(slice(None),) * nd + (0,)] = to_flip
        else:
            b2[(slice(None),) * nd + (D - 1,)] = to_flip + self._k(q, D - 1) * stay
            for k in range(D - 1):  # forced stays: dwell k -> k + 1, same heading
                b2[(slice(None),) * nd + (k,)] = self._k(q, k + 1)
        b3 = self._move_sum(b2, False, moves)  # (cells, D, theta, a')
        return _log(b3 @ np.swapaxes(act, -1, -2)) + top  # (cells, D, theta, a)

    def action_steps(self, probs: dict[str, np.ndarray]) -> list[np.ndarray | None]:
        """Per frame, the action table of the transition into it (None: the counted one).

        Where the task has no stop action and ``moving`` ``(T, 2)`` is given, a still frame
        keeps the action of the frame before (its label is the last motion's, by the
        labels' definition): ``P(a' | a) = m * counted(a' | a) + (1 - m) * [a' = a]``, with
        ``m`` the probability that the frame moved since the one before.
        """
        t_len = len(probs[self.coords[0]])
        if "moving" not in probs or self.task.stop_action is not None:
            return [None] * t_len
        m = np.clip(np.asarray(probs["moving"], np.float64)[:, 1], self.model.config.floor, 1)
        counted, eye = np.exp(self.model.log_action), np.eye(self.na)
        return [np.log(mi * counted + (1 - mi) * eye) for mi in m]

    def _advance(
        self, prev: np.ndarray, gap: int, reduce: str, log_action: np.ndarray | None = None
    ):
        """``gap`` transitions; the last, into the frame with evidence, with ``log_action``."""
        ptrs = []
        for i in range(gap):
            prev, p = self.step(prev, reduce, log_action if i == gap - 1 else None)
            ptrs.append(p)
        return prev, ptrs

    def segments(self, frames: np.ndarray) -> list[np.ndarray]:
        """Index runs of a track whose frame gaps the chain bridges."""
        frames = np.asarray(frames)
        cut = np.flatnonzero(np.diff(frames) > self.model.config.max_gap) + 1
        return np.split(np.arange(len(frames)), cut)

    def labels_of(self, state: tuple[int, ...]) -> tuple[int, ...]:
        """(cell..., theta, action) of a full state (the dwell dropped)."""
        return (*state[: self.nd], state[self.nd + 1], state[self.nd + 2])

    # -- decoders -----------------------------------------------------------------------
    def viterbi(self, probs: dict[str, np.ndarray], frames: np.ndarray) -> dict[str, np.ndarray]:
        """MAP trajectory: head -> ``(T,)`` classes for the frames of one track (of the
        chain whose best path, with its prior, scores highest over the whole track)."""
        out = {h: np.zeros(len(frames), np.int64) for h in (*self.coords, "theta", "action")}
        probs = self.with_next_look(probs, frames)
        best: tuple[float, list] | None = None
        pieces = []
        for seg in self.segments(frames):
            p = {h: v[seg] for h, v in probs.items()}
            pieces.append((seg, self.emissions(p), self.action_steps(p)))
        for log_prior, mask in self.chains:
            score, paths = log_prior, []
            for seg, em, acts in pieces:
                path, s = self._viterbi(em + mask, np.asarray(frames)[seg], acts)
                score += s
                paths.append(path)
            if best is None or score > best[0]:
                best = (score, paths)
        assert best is not None
        for (seg, _, _), path in zip(pieces, best[1], strict=True):
            for i, state in zip(seg, path, strict=True):
                for j, h in enumerate(out):
                    out[h][i] = self.labels_of(state)[j]
        return self._place_flips(out, frames)

    def posterior(self, probs: dict[str, np.ndarray], frames: np.ndarray) -> dict[str, np.ndarray]:
        """Per frame and head the class of highest :meth:`marginals` (the most frames right
        per head; a frame's labels need not form a path the chain allows), with the turns'
        heading changes placed as in :meth:`viterbi`: head -> ``(T,)``."""
        marg = self.marginals(probs, frames)
        return self._place_flips({h: v.argmax(1) for h, v in marg.items()}, frames)

    def _place_flips(self, out: dict[str, np.ndarray], frames: np.ndarray) -> dict[str, np.ndarray]:
        """``out`` with :func:`turn_direction_runs` and :func:`place_turn_flips` applied per
        segment (as configured)."""
        cfg = self.model.config
        if (cfg.place_flips or cfg.turn_direction) and self.turns:
            frames = np.asarray(frames)
            for seg in self.segments(frames):
                if cfg.turn_direction:
                    out["action"][seg] = turn_direction_runs(
                        self.model, out["action"][seg], out["theta"][seg], frames[seg], self.turns
                    )
                if not cfg.place_flips:
                    continue
                out["theta"][seg] = place_turn_flips(
                    self.model, out["action"][seg], out["theta"][seg], frames[seg], self.turns
                )
        return out

    def _viterbi(
        self, em: np.ndarray, frames: np.ndarray, acts: list[np.ndarray | None]
    ) -> tuple[list[tuple[int, ...]], float]:
        score = self._prior() + em[0]
        history = []
        for t in range(1, len(em)):
            score, ptrs = self._advance(score, int(frames[t] - frames[t - 1]), "max", acts[t])
            score = score + em[t]
            history.append(ptrs)
        best = int(np.argmax(score))
        state = tuple(int(v) for v in np.unravel_index(best, self.shape))
        path = [state]
        for ptrs in reversed(history):
            for ptr_a, ptr_m, ptr_t in reversed(ptrs):
                state = self._back(state, ptr_a, ptr_m, ptr_t)
            path.append(state)
        return path[::-1], float(score.reshape(-1)[best])

    def _back(self, state, ptr_a, ptr_m, ptr_t) -> tuple[int, ...]:
        cell, (k1, th1, a1) = state[: self.nd], state[self.nd :]
        k0, th0 = divmod(int(ptr_t[(*cell, k1, th1, a1)]), self.nt)
        move = int(ptr_m[(*cell, k0, th0, a1)])
        prev_cell = tuple(c - d for c, d in zip(cell, self.model.moves[move], strict=True))
        a0 = int(ptr_a[(*prev_cell, k0, th0, a1)])
        return (*prev_cell, k0, th0, a0)

    def head_marginals(self, log_post: np.ndarray) -> dict[str, np.ndarray]:
        """Per-head marginals of one frame's log posterior over the full state."""
        p = np.exp(log_post - _lse(log_post))
        out = {}
        for h, axis in self.axes.items():
            out[h] = p.sum(axis=tuple(a for a in range(p.ndim) if a != axis))
        return out

    def marginals(self, probs: dict[str, np.ndarray], frames: np.ndarray) -> dict[str, np.ndarray]:
        """Forward-backward posteriors: head -> ``(T, n)`` for the frames of one track,
        mixed over the chains by their posterior weights over the whole track."""
        out = {h: np.zeros((len(frames), self.shape[a])) for h, a in self.axes.items()}
        frames = np.asarray(frames)
        probs = self.with_next_look(probs, frames)
        pieces = []
        for seg in self.segments(frames):
            p = {h: v[seg] for h, v in probs.items()}
            pieces.append((seg, self.emissions(p), self.action_steps(p)))
        scores, margs = [], []
        for log_prior, mask in self.chains:
            score, marg = log_prior, {h: np.zeros_like(v) for h, v in out.items()}
            for seg, em, acts in pieces:
                score += self._forward_backward(em + mask, acts, frames[seg], seg, marg)
            scores.append(score)
            margs.append(marg)
        for w, marg in zip(self.chain_weights(scores), margs, strict=True):
            for h in out:
                out[h] += w * marg[h]
        return out

    def _forward_backward(
        self,
        em: np.ndarray,
        acts: list[np.ndarray | None],
        f: np.ndarray,
        seg: np.ndarray,
        out: dict[str, np.ndarray],
    ) -> float:
        """Per-head posteriors of one segment into ``out[h][seg]``; returns its log likelihood."""
        alpha = [self._prior() + em[0]]
        for t in range(1, len(em)):
            a, _ = self._advance(alpha[-1], int(f[t] - f[t - 1]), "sum", acts[t])
            alpha.append(a + em[t])
        beta = np.zeros(self.shape)
        for t in range(len(em) - 1, -1, -1):
            for h, v in self.head_marginals(alpha[t] + beta).items():
                out[h][seg[t]] = v
            if t > 0:
                nxt = em[t] + beta
                for i in range(int(f[t] - f[t - 1])):  # the step into t first
                    nxt = self.back_step(nxt, acts[t] if i == 0 else None)
                beta = nxt
        return _lse(alpha[-1])


class OnlineDecoder:
    """Fixed-lag smoothing for one live track: :meth:`push` one frame's head probabilities,
    get back the decoded labels of the frame ``lag`` frames earlier (once it exists).

    ``lag = 0`` is filtering (forward messages only). :meth:`flush` releases the frames
    still held, smoothed with everything seen.
    """

    def __init__(self, model: TransitionModel, lag: int = 2) -> None:
        if lag < 0:
            raise ValueError(f"lag must be >= 0, got {lag}")
        self.dec = HMMDecoder(model)
        self.lag = lag
        self.reset()

    def reset(self) -> None:
        # per chain (see HMMDecoder.chains): the forward message of the newest frame, and
        # the log likelihood of the track's segments already released
        self.alpha: list[np.ndarray] | None = None
        self.done = [log_prior for log_prior, _ in self.dec.chains]
        # (frame, each chain's alpha, emission, the action table of the step into it)
        self.window: list[tuple[int, list[np.ndarray], np.ndarray, np.ndarray | None]] = []
        self.last_frame: int | None = None

    def _second_look(self, probs: dict[str, np.ndarray]) -> None:
        """Add this frame's ``prev_action`` to the evidence of the frame before it, still in
        the window (see :meth:`HMMDecoder.with_next_look`): its forward message takes the
        term as its emission would have, before the chain advances from it."""
        if self.dec.model.config.next_look == 0:
            return
        frame, alphas, em, act = self.window[-1]
        term = self.dec.next_look_term(np.asarray(probs["prev_action"])[None])[0]
        self.window[-1] = (frame, [a + term for a in alphas], em + term, act)
        self.alpha = [a + term for a in alphas]

    def push(self, frame: int, probs: dict[str, np.ndarray]) -> list[tuple[int, dict[str, int]]]:
        """Add frame ``frame``'s probabilities (head -> ``(n,)``); returns released frames."""
        one = {h: np.asarray(v)[None] for h, v in probs.items()}
        em, act = self.dec.emissions(one)[0], self.dec.action_steps(one)[0]
        released = []
        gap = None if self.last_frame is None else frame - self.last_frame
        if gap is not None and gap <= 0:
            raise ValueError(f"frames must increase: {frame} after {self.last_frame}")
        if gap == 1 and "prev_action" in probs and self.window:
            self._second_look(probs)
        if gap is None or gap > self.dec.model.config.max_gap:
            released = self.flush()
            if self.alpha is not None:  # a new segment: the last one's likelihood is known
                self.done = [d + _lse(a) for d, a in zip(self.done, self.alpha, strict=True)]
            alpha = [self.dec._prior() + em + mask for _, mask in self.dec.chains]
        else:
            alpha = [
                self.dec._advance(a, gap, "sum", act)[0] + em + mask
                for a, (_, mask) in zip(self.alpha, self.dec.chains, strict=True)
            ]
        self.alpha, self.last_frame = alpha, frame
        self.window.append((frame, alpha, em, act))
        if len(self.window) > self.lag:
            released.append(self._release(0))
            self.window.pop(0)
        return released

    def flush(self) -> list[tuple[int, dict[str, int]]]:
        out = [self._release(i) for i in range(len(self.window))]
        self.window = []
        return out

    def _release(self, i: int) -> tuple[int, dict[str, int]]:
        """The labels of window frame ``i``: per chain the smoothed posterior from the
        window's later frames, mixed by the chains' weights on everything seen."""
        assert self.alpha is not None
        weights = self.dec.chain_weights(
            [d + _lse(a) for d, a in zip(self.done, self.alpha, strict=True)]
        )
        marg: dict[str, np.ndarray] = {}
        for c, (w, (_, mask)) in enumerate(zip(weights, self.dec.chains, strict=True)):
            beta = np.zeros(self.dec.shape)
            for j in range(len(self.window) - 1, i, -1):
                nxt = self.window[j][2] + mask + beta
                for k in range(self.window[j][0] - self.window[j - 1][0]):
                    nxt = self.dec.back_step(nxt, self.window[j][3] if k == 0 else None)
                beta = nxt
            for h, v in self.dec.head_marginals(self.window[i][1][c] + beta).items():
                marg[h] = marg.get(h, 0) + w * v
        return self.window[i][0], {h: int(np.argmax(v)) for h, v in marg.items()}


DECODE_MODES = ("none", "viterbi", "posterior", "online")
#: the decoded row the reports lead with and ``sanet evaluate`` scores by default: per frame
#: the most probable class (why: ``docs/design/decoder.md``). Trajectories handed on
#: (``predict``, the IRL experiment) stay Viterbi paths, which the chain allows.
REPORT_DECODE = "posterior"


def _linear_actions(log_action: np.ndarray) -> np.ndarray:
    """An action table as probabilities: ``(a, a')``, or ``(D, a, a')`` from the per-dwell
    ``(D, 1, a, a')`` (whose batch axis then lines up with a message's dwell axis)."""
    act = np.exp(log_action)
    return act[:, 0] if act.ndim == 4 else act


def _lse(x: np.ndarray) -> float:
    """``log sum exp`` over every element of ``x``."""
    top = float(np.max(x))
    return top + float(np.log(np.sum(np.exp(x - top))))


def _log(p: np.ndarray) -> np.ndarray:
    """``log p`` with ``NEG`` for zeros (impossible states stay finite)."""
    with np.errstate(divide="ignore"):
        return np.maximum(np.log(p), NEG)


def dwell_ages(frames: np.ndarray, theta: np.ndarray, dwell: int) -> np.ndarray:
    """Per frame, the frames since the heading last changed, saturating at ``dwell - 1``
    (saturated before the first change): the dwell counter of :class:`HMMDecoder`."""
    frames, theta = np.asarray(frames), np.asarray(theta)
    out = np.full(len(frames), dwell - 1, np.int64)
    last = None
    for i in range(len(frames)):
        if i > 0 and theta[i] != theta[i - 1]:
            last = frames[i]
        if last is not None:
            out[i] = min(int(frames[i] - last), dwell - 1)
    return out


def turn_actions(task: TaskSpec) -> tuple[int, ...]:
    """The actions that turn a planar task's heading (none for other tasks)."""
    return task.motion_model.turn_actions(task)


def turn_runs(
    action: np.ndarray, theta: np.ndarray, frames: np.ndarray, turns: tuple[int, ...]
) -> list[tuple[int, int, int | None]]:
    """``(start, stop, offset)`` of every run of one turn action in a track whose frames
    ``start - 1 .. stop`` are consecutive (the headings before and after are seen);
    ``offset`` = index in the run of the first frame with the new heading, or None unless
    the heading changes exactly once in the run (and not at the frame after it)."""
    action, theta, frames = (np.asarray(v) for v in (action, theta, frames))
    out = []
    for i, j in _seen_runs(action, frames, turns, mixed=False):
        changes = np.flatnonzero(theta[i:j] != theta[i - 1 : j - 1])
        once = len(changes) == 1 and theta[j] == theta[j - 1]
        out.append((i, j, int(changes[0]) if once else None))
    return out


def _seen_runs(
    action: np.ndarray, frames: np.ndarray, turns: tuple[int, ...], mixed: bool
) -> Iterator[tuple[int, int]]:
    """``(start, stop)`` of every run of turn frames (of one turn action, or of any turns
    if ``mixed``) whose frames ``start - 1 .. stop`` are consecutive."""
    i, n = 0, len(action)
    while i < n:
        if action[i] not in turns:
            i += 1
            continue
        j = i
        while j < n and (action[j] in turns if mixed else action[j] == action[i]):
            j += 1
        if i > 0 and j < n and np.all(np.diff(frames[i - 1 : j + 1]) == 1):
            yield i, j
        i = j


def turn_steps(model: TransitionModel, turns: tuple[int, ...]) -> dict[int, int]:
    """Heading step (classes, mod the orientation count) -> the turn action that makes it,
    read off the counted heading table (its most probable non-zero step per turn)."""
    nt = model.log_heading.shape[0]
    p = np.exp(model.log_heading)  # (theta, action, theta')
    out = {}
    for a in turns:
        odds = [sum(p[t, a, (t + k) % nt] for t in range(nt)) for k in range(1, nt)]
        out[int(np.argmax(odds)) + 1] = a
    return out


def turn_direction_runs(
    model: TransitionModel,
    action: np.ndarray,
    theta: np.ndarray,
    frames: np.ndarray,
    turns: tuple[int, ...],
) -> np.ndarray:
    """Decoded actions of one track with every run of turn frames (left, right or both)
    whose headings before and after are seen and one step apart set to the turn that makes
    that step. Runs at a track's end or gap, and runs without a change of one step (none, or
    a reversal), are left alone."""
    action, theta, frames = np.array(action, copy=True), np.asarray(theta), np.asarray(frames)
    by_step = turn_steps(model, turns)
    nt = model.log_heading.shape[0]
    for i, j in _seen_runs(action, frames, turns, mixed=True):
        step = (int(theta[j]) - int(theta[i - 1])) % nt
        if step in by_step:
            action[i:j] = by_step[step]
    return action


def place_turn_flips(
    model: TransitionModel,
    action: np.ndarray,
    theta: np.ndarray,
    frames: np.ndarray,
    turns: tuple[int, ...],
) -> np.ndarray:
    """Decoded headings of one track with each decoded one-class turn's heading change moved
    to :meth:`TransitionModel.flip_offset` of its length (the headings before and after the
    turn kept). Turns at a track's end or gap, and turns of two classes, are left alone."""
    theta = np.array(theta, copy=True)
    nt = len(model.spec.orientations)
    for start, stop, _ in turn_runs(action, theta, frames, turns):
        before, after = int(theta[start - 1]), int(theta[stop])
        if (after - before) % nt not in (1, nt - 1):
            continue
        k = model.flip_offset(stop - start)
        theta[start : start + k] = before
        theta[start + k : stop] = after
    return theta


def decode_samples(
    model: TransitionModel,
    probs: dict[str, np.ndarray],
    tracks: np.ndarray,
    frames: np.ndarray,
    mode: str = "viterbi",
    lag: int = 2,
) -> dict[str, np.ndarray]:
    """Decoded classes of samples from many tracks: head -> ``(N,)``.

    ``tracks`` ``(N,)`` or ``(N, k)`` names the track of each sample (e.g. episode and
    expert), ``frames`` its frame index; samples may come in any order. ``mode``:
    ``"viterbi"`` (MAP path per track), ``"posterior"`` (:meth:`HMMDecoder.posterior`: per
    frame and head the class of highest forward-backward posterior over the whole track,
    the most frames right per head, though a frame's labels need not form a path) or
    ``"online"`` (fixed-lag smoothing, as live).
    """
    if mode not in DECODE_MODES[1:]:
        raise ValueError(f"unknown decode mode {mode!r}; use one of {DECODE_MODES[1:]}")
    dec = HMMDecoder(model)
    heads = (*dec.coords, "theta", "action")
    n = len(frames)
    out = {h: np.zeros(n, np.int64) for h in heads}
    keys = np.asarray(tracks).reshape(n, -1)
    _, track_id = np.unique(keys, axis=0, return_inverse=True)
    for tid in np.unique(track_id):
        sel = np.flatnonzero(track_id.ravel() == tid)
        sel = sel[np.argsort(np.asarray(frames)[sel], kind="stable")]
        f = np.asarray(frames)[sel]
        p = {h: np.asarray(probs[h])[sel] for h in (*heads, *aux_heads.names()) if h in probs}
        if mode != "online":
            lab = (dec.viterbi if mode == "viterbi" else dec.posterior)(p, f)
            for h in heads:
                out[h][sel] = lab[h]
        else:
            online = OnlineDecoder(model, lag)
            got = []
            for i, fr in enumerate(f):
                got += online.push(int(fr), {h: v[i] for h, v in p.items()})
            got += online.flush()
            pos = {int(fr): k for k, fr in zip(sel, f, strict=True)}
            for fr, lab in got:
                for h in heads:
                    out[h][pos[fr]] = lab[h]
    return out


def label_sequences(
    labels: dict[str, np.ndarray], tracks: np.ndarray, frames: np.ndarray
) -> list[dict[str, np.ndarray]]:
    """Per-track label sequences sorted by frame (the input of :meth:`TransitionModel.fit`)."""
    n = len(frames)
    keys = np.asarray(tracks).reshape(n, -1)
    _, track_id = np.unique(keys, axis=0, return_inverse=True)
    out = []
    for tid in np.unique(track_id):
        sel = np.flatnonzero(track_id.ravel() == tid)
        sel = sel[np.argsort(np.asarray(frames)[sel], kind="stable")]
        out.append({"frame": np.asarray(frames)[sel], **{h: v[sel] for h, v in labels.items()}})
    return out


DECODER_NAME = "decoder.json"  # beside a checkpoint's model.safetensors


def load_decoder(model_dir) -> TransitionModel | None:
    """The transition model saved beside a checkpoint by training, or None if there is none."""
    import json
    from pathlib import Path

    path = Path(model_dir) / DECODER_NAME
    if not path.exists():
        return None
    try:
        return TransitionModel.from_dict(json.loads(path.read_text()))
    except json.JSONDecodeError as e:
        raise ValueError(f"{path}: not valid JSON ({e})") from None
