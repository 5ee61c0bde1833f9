"""Bags recorded with an older HubForcePsd (before its optional uncertainty-band fields) are still read.

The old definition is the ``HubForcePsd.msg`` of the commit before the band
fields were appended (``git show be5aa08~1:tyre_wave_interfaces/msg/HubForcePsd.msg``,
its fields below).  A real bag (rosbags' writer, the old definition and its own
type hash stored) holds measured PSDs of that type; ``tyre-wave validate`` must
compare with them as with a current bag, and a stored definition that lacks a
field the package reads, or only part of the band, is still refused.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from helpers.paths import DEFAULT_CONFIG
from tyre_wave_ros.cli.main import main

#: The fields of HubForcePsd before the band fields (the comments do not enter the definition or its hash).
OLD_HUB_FORCE_PSD = """\
std_msgs/Header header
float64[] frequencies_hz
float64[] total_n2_per_hz
float64[] contact_patch_n2_per_hz
float64[] free_belt_n2_per_hz
float64[] free_acoustic_n2_per_hz
float64[] forced_acoustic_n2_per_hz
float64[] circumferential_n2_per_hz
float64[] total_level_db
"""
F = np.arange(10.0, 3600.0, 10.0)
STAMP0 = 1_767_225_600 * 10**9
MEASURED = '/hub/force_psd_measured'


def _old_store(definition: str = OLD_HUB_FORCE_PSD):
    """Return a Jazzy typestore with this package's messages, HubForcePsd as ``definition``."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    from tyre_wave_ros.bag.typestore import DISPLACEMENT_PSD, HUB_FORCE_PSD, find_msg_dir

    store = get_typestore(Stores.ROS2_JAZZY)
    text = (find_msg_dir() / 'DisplacementPsd.msg').read_text(encoding='utf-8')
    store.register({**get_types_from_msg(text, DISPLACEMENT_PSD), **get_types_from_msg(definition, HUB_FORCE_PSD)})
    return store


def _write_old_bag(path, road, measured, definition: str = OLD_HUB_FORCE_PSD, storage: str = 'sqlite3'):
    from rosbags.rosbag2 import StoragePlugin, Writer

    from tyre_wave_ros.bag.messages import header_message
    from tyre_wave_ros.bag.typestore import DISPLACEMENT_PSD, HUB_FORCE_PSD

    store = _old_store(definition)
    fields = {name: spec for name, spec in store.fielddefs[HUB_FORCE_PSD][1]}
    plugin = StoragePlugin.SQLITE3 if storage == 'sqlite3' else StoragePlugin.MCAP
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        inputs = writer.add_connection('/contact_patch/displacement_psd', DISPLACEMENT_PSD, typestore=store)
        meas = writer.add_connection(MEASURED, HUB_FORCE_PSD, typestore=store)
        for i in range(2):
            stamp = STAMP0 + i * 10**8
            msg = store.types[DISPLACEMENT_PSD](header=header_message(store, stamp, 'rear_left'), frequencies_hz=F,
                                                psd_m2_per_hz=road, averages=8, window='hann')
            writer.write(inputs, stamp + 1000, store.serialize_cdr(msg, DISPLACEMENT_PSD))
            values = {name: np.zeros(F.size) for name in fields if name not in ('header', 'frequencies_hz')}
            if 'total_n2_per_hz' in values:
                values['total_n2_per_hz'] = measured
            m = store.types[HUB_FORCE_PSD](header=header_message(store, stamp, 'rear_left'), frequencies_hz=F,
                                           **values)
            writer.write(meas, stamp + 2000, store.serialize_cdr(m, HUB_FORCE_PSD))
    return store


@pytest.mark.parametrize('storage', ['sqlite3', 'mcap'])
def test_a_bag_with_the_old_hub_force_psd_is_validated(tmp_path, capsys, storage):
    from rosbags.highlevel import AnyReader

    from tyre_wave_ros.bag.reader import Bag
    from tyre_wave_ros.bag.typestore import HUB_FORCE_PSD, typestore
    from tyre_wave_ros.model import load_tyre_yaml
    from tyre_wave_ros.model.hubforce import hub_force_transfer
    from tyre_wave_ros.ros.psd_conversions import hub_force_psd_band_from_msg, hub_force_psd_from_msg
    from tyre_wave_ros.signal import road_psd_temporal

    road = road_psd_temporal(F, 15.0, 'C')
    h2 = np.abs(hub_force_transfer(load_tyre_yaml(DEFAULT_CONFIG), F).total) ** 2
    old = _write_old_bag(tmp_path / 'bag', road, 2.0 * h2 * road, storage=storage)      # measured: +3.01 dB
    assert old.hash_rihs01(HUB_FORCE_PSD) != typestore().hash_rihs01(HUB_FORCE_PSD)     # really another definition
    with Bag(tmp_path / 'bag') as bag:
        topic = bag.topic(MEASURED, (HUB_FORCE_PSD,))
        msg = bag.deserialize(next(raw for _, _, _, raw in bag.messages([topic])), topic.msgtype)
    f, fields = hub_force_psd_from_msg(msg)
    np.testing.assert_array_equal(f, F)
    np.testing.assert_array_equal(fields['total_n2_per_hz'], 2.0 * h2 * road)
    assert hub_force_psd_band_from_msg(msg) is None
    out = tmp_path / 'out'
    assert main(['validate', str(tmp_path / 'bag'), '--config', str(DEFAULT_CONFIG), '--topic',
                 '/contact_patch/displacement_psd', '--measured-topic', MEASURED, '--out', str(out),
                 '--no-plots']) == 0
    assert '2 messages: 2 compared, 0 predicted only, 0 skipped' in capsys.readouterr().out
    report = json.loads((out / 'report.json').read_text())
    assert report['overall']['level_diff_db'] == pytest.approx(-10 * np.log10(2.0), abs=1e-9)
    # the predictions are current HubForcePsd messages, the band fields empty
    with AnyReader([out / 'predictions']) as reader:
        conns = list(reader.connections)
        msgs = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages()]
    assert conns[0].digest == typestore().hash_rihs01(HUB_FORCE_PSD)
    assert len(msgs) == 2 and all(m.total_level_db_lower.size == m.total_level_db_upper.size == 0 for m in msgs)
    assert all(m.band_confidence == 0.0 and hub_force_psd_band_from_msg(m) is None for m in msgs)
    np.testing.assert_allclose(msgs[0].total_n2_per_hz, h2 * road, rtol=1e-12)


@pytest.mark.parametrize(('definition', 'missing'), [
    (OLD_HUB_FORCE_PSD.replace('float64[] total_n2_per_hz\n', ''), 'field total_n2_per_hz missing'),
    (OLD_HUB_FORCE_PSD + 'float64[] total_level_db_lower\n', 'field total_level_db_upper missing'),
])
def test_a_stored_hub_force_psd_lacking_a_read_field_or_part_of_the_band_is_refused(tmp_path, definition, missing):
    from tyre_wave_ros.bag.errors import BagError
    from tyre_wave_ros.bag.reader import Bag
    from tyre_wave_ros.bag.typestore import HUB_FORCE_PSD

    _write_old_bag(tmp_path / 'bag', np.ones(F.size), np.ones(F.size), definition)
    with Bag(tmp_path / 'bag') as bag, pytest.raises(BagError, match=missing) as info:
        bag.topic(MEASURED, (HUB_FORCE_PSD,))
    assert '\n' not in str(info.value) and MEASURED in str(info.value)
