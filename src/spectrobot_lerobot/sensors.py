"""Presets for the SpectRobot paper's seven tactile sensors (Table 1, "Sensors evaluated"), plus a contact
microphone for the sound-card chain.

Pure data and a lookup; nothing here touches a device or the spectrogram. A preset gives a sensor's
physical unit, a nominal sensitivity (volts per unit) to turn a voltage stream into that unit, its useful
band and a dB window for each acquisition chain:

- `daq`: a 24-bit IEPE/voltage acquisition system (the paper's Dewesoft IOLITE via openDAQ), up to 200 kS/s;
- `teensy`: the low-cost chain (ADS8688, 16 bit, +-10.24 V, 15 kHz anti-alias filter, Teensy 4.1), whose
  noise is about ten times the daq chain's in RMS (+20 dB in PSD where the chain, not the sensor, sets the
  floor);
- `soundcard`: a USB audio interface (16-24 bit, 44.1-192 kS/s, AC-coupled line or instrument input of about
  1 V peak at full scale, anti-alias filter near 0.45 x the sample rate). Its floor is typically -150 to
  -130 dB re 1 V^2/Hz (a good 24-bit interface: about -100 dBFS over 24 kHz; a cheap 16-bit dongle: 15 dB
  worse). The source reports FS (fraction of full scale) unless `source.full_scale_v` is set, then volts,
  and only volts get the sensitivity conversion: the windows below are in the preset's unit, i.e. for a
  source in volts. Without `full_scale_v` the voltage sensors (pzt_disk, contact_microphone) are shown in FS,
  which is their volts shifted by 20*log10(full-scale volts) dB (within +-5 dB for 0.5-1.8 V); for the
  others set `full_scale_v`. These chain values are typical, from the interfaces' data-sheet class, not
  measured. Sensors that need DC or bridge excitation (the strain gauge) or a charge amplifier (the passive
  Dragonfly) have no sound-card chain; IEPE sensors need an IEPE-to-line adapter in front of the card.

The numbers are nominal starting points from the sensors' data-sheet class and the paper's text, not
calibrations: record with `spectrobot-calibrate` and set `sensitivity`, `db_min`, `db_max` from your own
chain. Windows are in dB re 1 unit^2/Hz after the sensitivity conversion.
"""

from __future__ import annotations

from dataclasses import dataclass

CHAINS = ("daq", "teensy", "soundcard")


@dataclass(frozen=True)
class ChainPreset:
    """How one sensor looks through one acquisition chain."""

    f_max: float  # Hz: the top of the useful band (clamped to the Nyquist frequency of the sample rate)
    db_min: float  # dB re 1 unit^2/Hz, a little below the chain's noise floor in this unit
    db_max: float  # dB re 1 unit^2/Hz, above the strongest shaking impacts


@dataclass(frozen=True)
class SensorPreset:
    name: str  # the `sensor:` value
    title: str
    reference: str  # the part the paper used
    measurement: str
    unit: str
    sensitivity: float  # V per unit, nominal (1.0 for a sensor whose unit is V)
    chains: dict[str, ChainPreset]
    good: str
    bad: str
    evaluated_on_teensy: bool = False  # the paper's low-cost chain tested only three sensors
    from_paper: bool = True  # one of the paper's seven (Table 1); False: added for a cheaper chain

    def chain(self, name: str) -> ChainPreset:
        if name not in self.chains:
            raise ValueError(f"sensor={self.name!r} has no preset for the {name!r} acquisition chain (the source "
                             f"type's chain): it has {', '.join(sorted(self.chains))}; give f_max, db_min, db_max "
                             "yourself, or pick a sensor with that chain")
        return self.chains[name]


Chain = tuple[float, float, float]  # f_max, db_min, db_max


def _chains(daq: Chain, teensy: Chain, soundcard: Chain | None = None) -> dict[str, ChainPreset]:
    chains = {"daq": ChainPreset(*daq), "teensy": ChainPreset(*teensy)}
    if soundcard is not None:
        chains["soundcard"] = ChainPreset(*soundcard)
    return chains


# Teensy band: 10 kHz for all (the ADS8688's 15 kHz anti-alias filter; the paper ran it at 0-10 kHz).
SENSORS: dict[str, SensorPreset] = {p.name: p for p in (
    SensorPreset(
        "mems_accelerometer", "MEMS accelerometer", "ADXL356CZ", "acceleration", "g", 0.080,
        # ~80 ug/rtHz sensor noise (-82 dB re g^2/Hz) dominates every chain; resonance near 5 kHz. A sound card's
        # AC-coupled input drops the DC part (gravity, slow motion)
        _chains((10_000.0, -95.0, -25.0), (10_000.0, -95.0, -25.0), (10_000.0, -95.0, -25.0)),
        good="cheap, tiny, responds down to DC (gravity, slow motion) and to impacts",
        bad="bandwidth capped by a resonance near 5 kHz; higher noise than IEPE accelerometers",
        evaluated_on_teensy=True),
    SensorPreset(
        "iepe_accelerometer", "IEPE accelerometer", "PCB TLD352A56", "acceleration", "g", 0.100,
        # ~5 ug/rtHz (-106 dB); flat to 10 kHz, usable towards its ~25 kHz resonance
        # sound card (behind an IEPE-to-line adapter): the card's floor in g, about 5 dB over the daq chain's
        _chains((25_000.0, -115.0, -35.0), (10_000.0, -105.0, -35.0), (25_000.0, -110.0, -35.0)),
        good="low noise, stiff, high resonance: clean high-bandwidth vibration",
        bad="no static response; expensive; needs IEPE current (an IEPE converter on the low-cost chain)"),
    SensorPreset(
        "iepe_load_cell", "IEPE load cell", "PCB 208C02", "force", "N", 0.01124,
        # 50 mV/lbf; ~0.001 lbf rms resolution (-95 dB re N^2/Hz); upper limit ~36 kHz
        _chains((36_000.0, -100.0, -30.0), (10_000.0, -90.0, -30.0), (36_000.0, -95.0, -30.0)),
        good="resultant force through the gripper, high sensitivity and bandwidth",
        bad="no static force; measures only at its mount, so the gripper must put it in the load path"),
    SensorPreset(
        "strain_gauge", "Metallic strain gauge", "HBK VA73K1.6/350_E", "strain", "um/m", 1.0e-5,
        # full bridge, gauge factor 2, 5 V excitation, no amplifier gain: 10 uV per um/m. Tiny output: the
        # chain's noise sets the floor (~-50 dB re (um/m)^2/Hz on the daq chain). Set your amplifier's gain.
        _chains((10_000.0, -60.0, 10.0), (10_000.0, -40.0, 30.0)),
        good="measures static strain too; well understood; cheap gauges",
        bad="fiddly bonding and soldering, low output, temperature drift, needs bridge excitation and gain"),
    SensorPreset(
        "iepe_dragonfly", "IEPE Dragonfly strain sensor", "DGF-UNI-W220405-10", "strain", "um/m", 0.010,
        # x10 built-in gain; 0.06 um/m dynamic resolution in the paper's chain; 0.04 Hz-100 kHz
        _chains((100_000.0, -80.0, -10.0), (10_000.0, -75.0, -5.0), (90_000.0, -75.0, -10.0)),
        good="very sensitive, small and light, 0.04 Hz-100 kHz, low-impedance output for long cables",
        bad="dynamic only; needs IEPE current (an IEPE converter on the low-cost chain)",
        evaluated_on_teensy=True),
    SensorPreset(
        "passive_dragonfly", "Passive Dragonfly strain sensor", "DGF-UNI-AA20405-10", "strain", "um/m", 0.001,
        # same film without the x10 IEPE stage: the chain's noise is ten times larger in strain units
        _chains((100_000.0, -70.0, 0.0), (10_000.0, -55.0, 5.0)),
        good="no sensor-side power, free choice of acquisition chain, same small footprint",
        bad="charge output without buffering: more sensitive to cable noise and input impedance"),
    SensorPreset(
        "pzt_disk", "PZT disk (bare)", "15 mm diameter", "voltage", "V", 1.0,
        # volts straight from the disk: impacts reach volts, floor set by chain and cabling. Sound card: through
        # a series resistor into a line/instrument input (docs/soundcard.md); a cheap card's floor, cable hum
        _chains((100_000.0, -125.0, -45.0), (10_000.0, -115.0, -35.0), (90_000.0, -130.0, -45.0)),
        good="very cheap, strong piezoelectric response to impacts, vibration and slip transients",
        bad="brittle, contains lead, output depends strongly on connections, cabling and shielding",
        evaluated_on_teensy=True),
    SensorPreset(
        "contact_microphone", "Piezo contact microphone", "housed piezo pickup with a 6.35 mm jack", "voltage", "V",
        1.0,
        # not from the paper; typical, not measured. A piezo disk in a housing (a clip-on instrument pickup):
        # the housing's mass and its mounting damp what is above ~15 kHz; output tens of mV to volts on impacts
        _chains((20_000.0, -130.0, -50.0), (10_000.0, -115.0, -40.0), (20_000.0, -130.0, -50.0)),
        good="no soldering: plugs into an instrument (Hi-Z) or line input; housed, robust, 5-20 EUR",
        bad="housing and mounting pressure colour the response and cap it near 15-20 kHz; needs a high-impedance "
            "input for the low frequencies",
        from_paper=False),
)}

def sensor_preset(name: str) -> SensorPreset:
    """The preset called `name`; a ValueError lists the allowed names otherwise."""
    try:
        return SENSORS[name]
    except (KeyError, TypeError):
        raise ValueError(f"sensor={name!r} is invalid: allowed {sorted(SENSORS)}") from None
