"""Markdown report pages with figures; one module a page, each with render(con, out_dir) -> str."""
