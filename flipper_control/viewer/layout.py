"""foxglove/flipper_layout.json, built with the Foxglove SDK's typed layout classes.

One layout for the live view and for a recorded bag: both carry the same topics. The 3D
panel shows the URDF from robot_description placed by /tf and /tf_static (the body in
odom by the mock's odom -> base_link), with the membrane; plots show spread, area, thrust and
drag per side (commanded and measured estimates), the gait phase, the driver's
diagnostics, a teleop pad on cmd_vel and the e-stop buttons. Regenerate with
`python -m flipper_control.viewer.layout --out foxglove/flipper_layout.json`; a test checks
the checked-in file and every topic and field path in it.
"""

import argparse
import json
from pathlib import Path
import sys

import foxglove.layouts as fl

from flipper_control.robot.description import BASE_FRAME, ODOM_FRAME
from flipper_control.yaml_file import package_share

ESTIMATE = '/flipper/estimate'
# FlipperEstimate.SOURCE_COMMANDED / SOURCE_MEASURED (test_layout checks them).
SOURCES = {'commanded': 0, 'measured': 1}
SIDE_COLORS = {'left': '#1f77b4', 'right': '#d62728'}


def layout_file() -> Path:
    return package_share() / 'foxglove' / 'flipper_layout.json'


def _estimate_plot(title: str, field: str, unit: str) -> fl.PlotPanel:
    series = [fl.PlotSeries(value=f'{ESTIMATE}{{source=={number}}}.{side}.{field}',
                            label=f'{side} {source}', color=SIDE_COLORS[side],
                            line_style='solid' if source == 'measured' else 'dashed',
                            timestamp_method='headerStamp')
              for side in SIDE_COLORS for source, number in SOURCES.items()]
    return fl.PlotPanel(title=f'{title} ({unit})', config=fl.PlotConfig(paths=series))


def _forces_plot() -> fl.PlotPanel:
    series = [fl.PlotSeries(value=f'{ESTIMATE}{{source=={SOURCES["measured"]}}}.{side}.{field}',
                            label=f'{side} {field}', color=SIDE_COLORS[side],
                            line_style='solid' if field == 'thrust' else 'dotted',
                            timestamp_method='headerStamp')
              for side in SIDE_COLORS for field in ('thrust', 'drag')]
    return fl.PlotPanel(title='thrust and drag, measured (N)', config=fl.PlotConfig(paths=series))


def _three_dee() -> fl.ThreeDeePanel:
    return fl.ThreeDeePanel(title='robot', config=fl.ThreeDeeConfig(
        follow_tf=BASE_FRAME, fixed_frame=ODOM_FRAME,
        layers={'grid': fl.BaseRendererGridLayerSettings(frame_id=ODOM_FRAME, size=2.0),
                'urdf': fl.BaseRendererUrdfLayerSettings(
                    label='flipper_robot', source_type='topic', topic='/robot_description',
                    control_mode='transforms')},
        topics={'/flipper/membrane': fl.BaseRendererSceneUpdateTopicSettings(visible=True)}))


def _operator() -> fl.SplitContainer:
    buttons = [fl.ServiceCallPanel(title=title, config=fl.ServiceCallConfig(
        service_name=name, request_payload='{}', button_text=title, button_color=color))
        for title, name, color in (('E-STOP', '/estop', '#d62728'),
                                   ('reset e-stop', '/reset_estop', '#7f7f7f'),
                                   ('start', '/flipper/start', '#2ca02c'),
                                   ('stop', '/flipper/stop', '#ff7f0e'))]
    teleop = fl.TeleopPanel(title='cmd_vel', config=fl.TeleopConfig(
        topic='/cmd_vel', publish_rate=5.0,
        up_button=fl.TeleopButton(field='linear-x', value=0.05),
        down_button=fl.TeleopButton(field='linear-x', value=0.0),
        left_button=fl.TeleopButton(field='angular-z', value=0.3),
        right_button=fl.TeleopButton(field='angular-z', value=-0.3)))
    return fl.SplitContainer(direction='column', items=[
        fl.SplitItem(proportion=2, content=teleop),
        *[fl.SplitItem(content=button) for button in buttons]])


def flipper_layout() -> fl.Layout:
    plots = fl.SplitContainer(direction='column', items=[
        fl.SplitItem(content=_estimate_plot('total spread', 'spread_angle', 'rad')),
        fl.SplitItem(content=_estimate_plot('spread area', 'area', 'm^2')),
        fl.SplitItem(content=_forces_plot()),
        fl.SplitItem(content=fl.StateTransitionsPanel(
            title='gait phase', config=fl.StateTransitionsConfig(paths=[
                fl.StateTransitionsSeries(value='/flipper/gait_state.phase', label='phase'),
                fl.StateTransitionsSeries(value='/flipper/gait_state.mode', label='mode')])))])
    health = fl.SplitContainer(direction='column', items=[
        fl.SplitItem(proportion=2, content=fl.DiagnosticsSummaryPanel(
            title='driver diagnostics', config=fl.DiagnosticsSummaryConfig(
                topic_to_render='/diagnostics'))),
        fl.SplitItem(content=fl.RawMessagesPanel(
            title='gait state', config=fl.RawMessagesConfig(topic_path='/flipper/gait_state'))),
        fl.SplitItem(proportion=2, content=_operator())])
    return fl.Layout(content=fl.SplitContainer(direction='row', items=[
        fl.SplitItem(proportion=2, content=_three_dee()),
        fl.SplitItem(proportion=2, content=plots),
        fl.SplitItem(proportion=1, content=health)]))


def layout_json() -> str:
    """Return the layout as Foxglove imports it (indented, so that a diff reads)."""
    return json.dumps(json.loads(flipper_layout().to_json()), indent=2) + '\n'


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='python -m flipper_control.viewer.layout',
                                     description=__doc__.splitlines()[0])
    parser.add_argument('--out', help='write here (default: print)')
    args = parser.parse_args(argv)
    if args.out:
        try:
            Path(args.out).write_text(layout_json())
        except OSError as error:
            print(f'layout: error: cannot write {args.out}: {error.strerror}', file=sys.stderr)
            return 2
    else:
        print(layout_json(), end='')
    return 0


if __name__ == '__main__':
    sys.exit(main())
