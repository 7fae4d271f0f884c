"""reports: paper-style tables, figures and one Markdown report per run.

Reads results (pandas tables, plain arrays handed over by the harness) and writes
Markdown / CSV / LaTeX tables and PNG figures. Renders nothing 3-D and imports no other
package of this project.
"""
