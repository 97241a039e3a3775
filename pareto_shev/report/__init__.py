"""Reports: run figures, sweep figures and the HTML page (templates)."""
