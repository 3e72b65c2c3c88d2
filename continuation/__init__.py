"""continuation: pseudo-arclength continuation over relax problems (next issue)."""
