"""One cell of the label matrix (benchmarks/label_matrix.py) as an expression: a Time, Space
and Flow, a Shape Form, Retreating or not, at parameter ``u`` on the lines."""

from __future__ import annotations

from labanrec.laban.expressions import Effort, Expression, Shape
from labanrec.laban.vocabulary import (
    Directional,
    Flow,
    ShapeForm,
    ShapeQuality,
    Space,
    Time,
    Weight,
)


def cell_expression(
    time: Time, space: Space, flow: Flow, form: ShapeForm, u: float,
    directional: Directional | None = None, name: str = "cell", title: str = "Cell",
    weight: Weight = Weight.STRONG,
) -> Expression:  # fmt: skip
    """The cell's expression: Weight Strong unless given, the waypoints at u, u + 0.02, u
    on A, B, C."""
    return Expression(
        name=name,
        title=title,
        effort=Effort(time=time, space=space, flow=flow, weight=weight),
        shape=Shape(
            form=form,
            quality=None if directional is None else ShapeQuality.RETREATING,
            directional=directional,
        ),
        line_params=(u, u + 0.02, u),
    )
