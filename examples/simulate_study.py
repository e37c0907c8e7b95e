"""Simulate a study before deploying it: which reward and which policy, over how many visitors?

The paper's per-arm success rates (from its uniform-sampling days) stand in for the
visitors; each design is replayed many times, seeded, so the comparison is fair.

    python examples/simulate_study.py [--replications 300]
"""

from __future__ import annotations

import argparse

from speechbandit.sim import paper_environment, simulate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--replications", type=int, default=300)
    parser.add_argument("--rounds", type=int, default=450, help="visitors per deployment")
    args = parser.parse_args()

    print(f"{args.rounds} visitors, {args.replications} simulated deployments per design\n")
    print(f"{'reward':<7}{'policy':<22}{'reward/visitor':>15}{'regret':>9}  most chosen")
    for reward in ("R_u", "R_c", "R_t"):
        env = paper_environment(reward, source="uniform")
        designs = {
            "uniform": {"policy": "uniform"},
            "thompson": {"policy": "thompson"},
            "thompson, lambda=0.99": {"policy": "thompson", "forgetting": 0.99},
        }
        for label, design in designs.items():
            options = {k: v for k, v in design.items() if k != "policy"}
            result = simulate(
                design["policy"],
                env,
                rounds=args.rounds,
                replications=args.replications,
                seed=1,
                **options,
            )
            per_visitor = result.mean_cumulative_reward / args.rounds
            print(
                f"{reward:<7}{label:<22}{per_visitor:>15.3f}{result.mean_regret:>9.1f}"
                f"  {result.most_chosen_arm} (best: {result.best_arm})"
            )


if __name__ == "__main__":
    main()
