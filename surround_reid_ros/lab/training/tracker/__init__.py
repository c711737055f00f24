"""Training SiamRPN++ on the benchmark's train split: crop cache, pair sampling, loss, loop."""
