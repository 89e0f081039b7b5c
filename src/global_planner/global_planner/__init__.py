"""Traditional and improved RRT* (band constraint, APF-biased steering, cleaning points as key nodes, shortcutting) and cleaning order for moving targets."""
