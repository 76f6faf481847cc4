"""A bag cut by a crash or a full disk made whole again (the role of `ros2 bag reindex`).

A file without its summary and footer (a killed recorder, a pulled card, a full disk)
reads with our reader to its last complete record, but not with rosbags or mcap's own
reader, and the folder may have no metadata.yaml. reindex rewrites what is readable into
files with summary, footer and the rosbag2 metadata record, writes metadata.yaml, and
keeps the original folder beside it as <name>.damaged: nothing is thrown away.
"""

from dataclasses import dataclass
from pathlib import Path
import shutil

from flipper_control.bag.errors import BagError
from flipper_control.bag.reader import BagReader, Recovery
from flipper_control.bag.writer import BagWriter


@dataclass
class ReindexReport:
    messages: int
    recovered: list[Recovery]   # the damage read around
    skipped: dict[str, str]     # topic -> why it could not be rewritten
    original: Path              # the folder as it was


def reindex(folder: str | Path) -> ReindexReport:
    """Rewrite a bag folder's readable messages into a valid bag at the same path."""
    folder = Path(folder)
    if not folder.is_dir():
        raise BagError(f'{folder}: reindex takes a bag folder (move a lone .mcap into one)')
    reader = BagReader(folder)
    work = folder.with_name(f'.{folder.name}.reindex')
    shutil.rmtree(work, ignore_errors=True)
    writer = BagWriter(work / folder.name)
    skipped, count = {}, 0
    offered = reader.offered_qos()
    for topic, type_name in reader.topics().items():
        try:
            writer.add_topic(topic, type_name, offered.get(topic))
        except BagError as error:   # a type not installed here: kept in the original
            skipped[topic] = str(error)
    for message in reader.messages():
        if message.topic not in skipped:
            writer.write(message.topic, message.data, message.log_time_ns,
                         message.publish_time_ns)
            count += 1
    writer.close()
    if writer.stopped:
        shutil.rmtree(work, ignore_errors=True)
        raise BagError(f'reindex stopped: {writer.stopped}; {folder} is untouched')
    original = _unused(folder.with_name(folder.name + '.damaged'))
    folder.rename(original)
    (work / folder.name).rename(folder)
    work.rmdir()
    return ReindexReport(count, reader.report.recovered, skipped, original)


def _unused(path: Path) -> Path:
    """path, or path.1, path.2 ... whichever does not exist yet."""
    candidate, number = path, 0
    while candidate.exists():
        number += 1
        candidate = path.with_name(f'{path.name}.{number}')
    return candidate
