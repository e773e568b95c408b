"""What the report says, in its own words (chapter + quote), and how modgait differs.

The report is *Learning walking skills for modular robots* (chapters 3-5). Quotes are
verbatim, typos included; equations are copied in the report's notation.
"""

from __future__ import annotations

REPORT_CLAIMS: dict[str, str] = {
    "ga_vs_nm": 'ch. 5.3.1: "the Simplex method converge toward a value of 3 where the Genetic Algorithm converge '
                'to a value of 5"; ch. 5.3.2: "the Simplex method converges toward a value of 20 and the Genetic '
                'Algorithm toward a value of 30"; ch. 5.3.3: "a convergence toward 4.0 after 10 generations for the '
                'Simplex method and 6.0 after 30 generation for the Genetic Algorithm"',
    "nm_faster": 'ch. 5.3.1: "it takes about 100 generations, which means 8000 [...] parameters trials for the GA '
                 'to converge, where the the Simplex method require 400 parameters trials"',
    "cpg_best": 'ch. 5.3.3: "The best results have been obtained using the CPG and the Genetic Algorithm" and, for '
                'Fourier and the LSM, "the learning algorithms are stuck in local minimum for these models"',
    "headline": 'ch. 5.3.2: "The 40 generation took 12 hours on a 8 processor machine."',
}

# One row per difference: topic, the report's words, what modgait does, why.
DEVIATIONS: list[dict[str, str]] = [
    {"topic": "CPG phase biases",
     "report": 'ch. 3.2: "The dynamic of the CPG is determined by a coupling weight matrix w_{ij} , a phase bias '
               'matrix between nodes φ_{ij} , the frequency of the different oscillator ω_i and the desired '
               'amplitude and offset of the oscillation."; ch. 5.3.2: "there is only 9 free parameters for this '
               'model" (1 frequency + 4 amplitudes + 4 offsets on 4 joints: the biases existed but were not learned; '
               'their values are not given)',
     "ours": "the biases are learned: φ_ij = ψ_j − ψ_i from per-joint phases ψ_2..ψ_4 (ψ_1 = 0), 12 parameters",
     "why": "the report does not give its fixed biases; learning them makes every fixed-lag gait (walk, trot, "
            "pace) reachable instead of imposing one"},
    {"topic": "CPG coupling sign",
     "report": "ch. 3.2, eq. (1): `φ̇_i = ω_i + Σ w_ij r_j sin(φ_i − φ_j − φ_ij)`",
     "ours": "`φ̇_i = 2π f + Σ w_ij r_j sin(φ_j − φ_i − φ_ij)` (sim/controllers/cpg.py)",
     "why": "with the report's sign and w_ij > 0 the locked pattern is unstable (two oscillators: "
            "d(φ_i − φ_j − φ_ij)/dt = +2 w r sin(·), the phases are pushed apart); ours is the attractive form of "
            "the EPFL model the report follows ([2]), under which the coupling would pull perturbed phases back to the "
            "pattern. In every run here, under our sign, the coupling acts only at rounding level (the phases start "
            "locked at their biases and, without feedback, nothing perturbs them: see Setup), so `coupling_weight` "
            "moves the joint targets by about 1e-13 rad (single trials can still differ through contact chaos, not "
            "systematically). The report's sign was not run: under it those rounding-level differences would grow "
            "(the locked state is unstable) and the locked pattern would not hold, so the sign is not shown inert"},
    {"topic": "CPG integration",
     "report": 'ch. 3.2.1: "we used a runge-kutta 4 integration method, with the same timestep as the simulation"',
     "ours": "one classic RK4 step per control period (control_hz, 100 Hz by default), several physics steps per "
             "control period",
     "why": "the oscillator's targets only reach the servos once per control period; the phase moves by at most "
            "2π · 3 Hz · 10 ms per step, well inside RK4's accuracy, at a fraction of the cost"},
    {"topic": "CPG amplitude / offset dynamics",
     "report": 'ch. 3.2: "a_r and a_x are gains to control the dynamic ($a_r = a_x = 20rad/s$ [2])"',
     "ours": "the same critically damped second-order dynamics, a_r = a_x = 20/s (`convergence_gain`)",
     "why": "as the report"},
    {"topic": "CPG frequency range",
     "report": "not stated",
     "ours": "one shared frequency f = freq_min + (p + 1)/2 (freq_max − freq_min); the range is the tuning pass's "
             "winner (below)",
     "why": "the report gives no range; the same tuning procedure picks it for the CPG as the frequency of the "
            "other controllers"},
    {"topic": "CPG angle scaling",
     "report": 'ch. 3.2.1: "The angles are scaled so that they initially fit in the range '
               '$\\left[-\\frac{\\pi}{2}, \\frac{\\pi}{2}\\right]$ and if during the learning process, they get '
               'bigger, then there is a saturation to prevent from impossible situations."',
     "ours": "each parameter in [-1, 1] maps to its own joint's half range h (π/2 for the quadruped's hinges, π/4 for "
             "a vertebra): amplitude R ∈ [0, h], offset X ∈ [−h/2, h/2] around the middle of the joint range; the "
             "target x + r cos φ can reach 3h/2 and is clipped (saturated) to the joint range [−h, h] "
             "(sim/controllers/cpg.py)",
     "why": "the report gives the range, not its mapping; on the quadruped's hinges our joint range is the "
            "report's [−π/2, π/2] and the clip is its saturation, but an amplitude and offset that both sit near "
            "their bounds already saturate, where the report's scaling (not given) may not; scaling to each joint's "
            "own range keeps one parameter box for bodies whose joints differ (a vertebra's range is ±π/4)"},
    {"topic": "CPG sensory feedback term",
     "report": 'ch. 3.2, eq. (1) with feedback: "$$\\dot{\\phi_i} = \\omega_i + \\sum w_{ij} * r_j * \\sin(\\phi_i - '
               '\\phi_j - \\varphi_{ij}) + a_\\phi * \\frac{\\dot{\\theta_{reali}} - \\dot{\\theta_i}}{r_i * '
               '\\sin(\\phi_i)}$$"',
     "ours": "a_φ (θ̇_real − θ̇_i) s / (s² + ε²) with s = r_i sin φ_i and ε = 0.05 rad, clipped to ±4π rad/s "
             "(sim/controllers/cpg.py; a_φ = `feedback_gain`); `feedback_gain` is 0 in every run of this report, so "
             "the term is off here (it is used only in experiments/fast-gaits.md)",
     "why": "the plain term is unbounded where sin φ_i = 0 (twice per cycle) and where r_i = 0 (the start of every "
            "trial, as the amplitudes rise from 0); the regularised term equals it away from those points"},
    {"topic": "Fourier base frequency",
     "report": 'not stated; ch. 3: "The Fourier Decomposition model [...] represent the angle functions with their '
               'Fourier Decomposition"; ch. 5.3.1: "n is the number of parameters, 20 for the Fourier '
               'Decomposition"',
     "ours": "a fixed base frequency `frequency_hz` (the tuning pass's winner) and 2 harmonics: 4 × (1 + 2·2) = 20 "
             "parameters, as the report",
     "why": "20 parameters on 4 joints fits an offset and two harmonics per joint; the frequency is not learned "
            "(the report's count leaves no room for it), so it is tuned like the other controllers' frequencies"},
    {"topic": "LSM reservoir",
     "report": 'ch. 3.3: "$$X_{t+1} = f(W_r * X_t)$$" and "we used 5 neurons so that the total number of '
               'parameters to be learned for a 4 degrees of freedom creature is 20"',
     "ours": "5 neurons, 20 learned output weights (× `weight_scale`), but in continuous time, "
             "τ dx/dt = −x + tanh(W_r x), τ set so the reservoir oscillates at `frequency_hz`",
     "why": "the discrete map's period is in simulation steps, so it would change with the timestep; the "
            "frequency and weight scale are tuned like the other controllers'"},
    {"topic": "LSM reservoir draw",
     "report": 'ch. 3.3: "A LSM is created from a random recurrent neural network that contains N neurons and is '
               'called the reservoir." and "Once this network is created, oscillations can be observed in the state '
               'of each neurons."',
     "ours": "W_r = ρ W0 / spectral radius(W0) with W0 ~ N(0, 1), drawn from `reservoir_seed` and **redrawn until "
             "it keeps oscillating** (complex unstable modes at the origin and a clear swing in the last third of a "
             "30-period run; sim/controllers/lsm.py); every LSM run here uses the one reservoir of "
             "`reservoir_seed` 0",
     "why": "a plain random reservoir can settle to a fixed point, and then the joints stop; the report observes "
            "oscillations, so we keep only reservoirs where that holds. This selects the reservoir: a plain random "
            "draw, as the report's words read, is not guaranteed to oscillate"},
    {"topic": "trial length",
     "report": 'ch. 4.4: "A first way to correct this was to take longer sample (about 20 sec of simulation)."',
     "ours": "20 s, the library default `duration_s` (see Setup: the length every run here used)",
     "why": "as the report. The physics study (docs/sim.md, \"Trial length: 10 s vs 20 s\"; data in "
            "experiments/physics-settings.json) is finished: on 100 gait vectors and trial seeds disjoint from the "
            "grid's, 10 s and 20 s trials rank gaits with Spearman rho 0.943 over all vectors (0.813 within the "
            "random, 0.947 within the learned ones), below its bar of 0.95, so 20 s was kept"},
    {"topic": "min of 3 trials",
     "report": 'ch. 4.1: "compute the results of the fitness function 3 times for each set of Parameters and only '
               'keep the minimum of these 3 test samples"',
     "ours": "the same (aggregate `min`, 3 trials); our three trials differ by seeded perturbations (heading, "
             "friction, masses, torques, initial angles)",
     "why": "the report's trials differed by the simulator's chaos; ours are reproducible from the trial seed"},
    {"topic": "settling",
     "report": 'ch. 4.4: "set all angles to a default value and wait for the structure to have a null velocity"',
     "ours": "a settle phase (at most `settle_max_s`) with the joints at their initial targets until the core rests",
     "why": "as the report"},
    {"topic": "fitness",
     "report": 'ch. 5.3: "the distance that a four-legged creature has walked during the learning period"',
     "ours": "planar distance (m) of the core from its settled position after one trial",
     "why": "the report's unit is its ODE world's; its numbers (3-30) cannot be compared with ours, only the ranking"},
    {"topic": "physics engine",
     "report": 'ch. 2.1: "I choose ODE for its simplicity to control different joints using this motors."',
     "ours": "pybullet",
     "why": "maintained, deterministic, installable with pip"},
    {"topic": "joint servo",
     "report": 'ch. 3.1: "though the use of PID is necessary in many robotics applications, we will try to avoid '
               'using the in the second part of the project"',
     "ours": "pybullet's position servo (a PID servo is an option, `servo: pid`)",
     "why": "the comparison (the second part) avoided the PID, as the report"},
    {"topic": "GA",
     "report": 'ch. 4.2.4: "we choose to use the population size to be 4n"; ch. 4.2.2: "λ = randomfloat([0.5; '
               '1.4])"; ch. 4.2.3: "We choose some elements to be mutated" with "a covariance matrix that depends '
               'of the population (for instance the co variance of p-nearest neighbours)"',
     "ours": "`ga-report`: exactly those operators, no mutation floor; like the report's tournament, ours never "
             "eliminates the best, so the best is kept without an elitism option; the settings the report leaves "
             "open are listed with the method in Setup. `ga-floor` (ours) adds the mutation floor (min_sigma 0.05) "
             "and elitism 1, which only takes the best out of tournaments it would win anyway (the same best "
             "survives; the random draws differ)",
     "why": "a method labelled the report's must be the report's; our improvements carry our label"},
    {"topic": "GA generations vs evaluations",
     "report": 'inconsistent. Ch. 4.2: "The evaluation step is just running the fitness function f over the new '
               'elements." (so survivors keep their fitness); but ch. 5.3.2: "It did require 20 generation for the '
               'genetic algorithm to converge, so 720 parameters estimations, as there is only 9 free parameters" '
               '(20 × 4 · 9) and ch. 5.3.1: "about 100 generations, which means 8000 (the population of a generation '
               'is 4 * n, where n is the number of parameters, 20 for the Fourier Decomposition) parameters trials" '
               '(100 × 4 · 20): these counts imply every generation evaluated all 4n, survivors included',
     "ours": "ch. 4.2's words: survivors keep their fitness, so a generation after the first evaluates only the 2n "
             "children: 720 evaluations = 29 generations of 48 on our 12-parameter CPG; 40 generations = 984 "
             "evaluations",
     "why": "we follow the text of the method's own chapter; budgets are compared in evaluations, so this changes "
            "the generations a budget buys, not its cost. The consequence under noise: a survivor's score (its "
            "min of 3 trials) is drawn once and never re-drawn, so a lucky score stays in the population, and keeps "
            "winning tournaments, for as long as its element survives; re-evaluating survivors, as the counts of "
            "ch. 5.3 imply, would re-draw that noise and weed lucky scores out, at up to twice the evaluations per "
            "generation. Which of the two the report's runs did is not known"},
    {"topic": "simplex",
     "report": "ch. 4.3, Algorithm 3: one point (reflection, then expansion or contraction) at a time",
     "ours": "`nm-report`: sequential (`speculative: false`); `nm-spec` (ours) evaluates the four candidate points "
             "of an iteration in one batch",
     "why": "the speculative batch costs up to 4 evaluations per iteration; the report's claim on evaluations needed "
            "is about the sequential simplex"},
    {"topic": "budgets",
     "report": "CPG: 720 evaluations (ch. 5.3.2); Fourier: 400 (simplex) to 8000 (GA) (ch. 5.3.1)",
     "ours": "CPG 720 for every method; Fourier and LSM 600 for every method",
     "why": "one budget per controller for every method, so the comparison is at equal cost"},
]
