"""The link budget (``hil/link_budget.py``): the leader's velocity broadcast at 50 Hz, with
50 Hz waypoints and 10 Hz telemetry per robot, fits 115200 baud for 1-8 followers; and its
sizes are those the firmware's radio driver writes."""

import pytest

from agc.firmware.drivers.xbee_radio import XBeeRadio
from agc.firmware.ports import Port
from agc.hil import link_budget as budget
from agc.link import auth, messages, xbee
from tests.bench import DeviceSerial


@pytest.mark.parametrize("followers", range(1, 9))
def test_every_uart_fits_115200_baud_with_the_broadcast(followers):
    load = budget.uart_load(followers)
    assert max(v["share"] for v in load.values()) < 0.9
    assert budget.channel_share(followers) < 0.7
    # the broadcast costs each follower's UART 50 RX frames a second, the leader's 50 TX
    without = budget.uart_load(followers, broadcast=False)
    assert load["follower1"]["from_radio"] - without["follower1"]["from_radio"] == \
        pytest.approx(50 * 52, abs=50)


def test_two_followers_leave_more_than_half_of_every_uart_free():
    assert max(v["share"] for v in budget.uart_load(2).values()) < 0.5
    assert budget.channel_share(2) < 0.45


def test_the_budget_counts_the_bytes_the_leaders_radio_writes():
    written = bytearray()
    port = Port("radio", DeviceSerial(lambda data: written.extend(data) or b""))
    radio = XBeeRadio(port)
    radio.sealer = lambda m: auth.seal(budget.KEY, 0x0010, 7, m)
    radio.send(0xFFFF, budget.VELOCITY)
    stream = next(s for s in budget.streams(2) if s.name == "leader velocity")
    assert len(written) == pytest.approx(stream.uart_bytes("tx"), abs=3)  # escapes vary
    assert stream.psdu_bytes() == len(auth.seal(budget.KEY, 0x0010, 7, budget.VELOCITY)) + 11
    frames = xbee.XBeeDecoder(2).feed(bytes(written))
    assert frames[0].data[0] == messages.TYPE_LEADER_VELOCITY and frames[0].dest16 == 0xFFFF
