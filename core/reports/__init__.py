"""Reports and exports of recordings: figures, the HTML session report, file summaries, tables."""
