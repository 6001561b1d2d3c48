// Drives the gate-level netlist of the UART board top, compiled by Verilator, bit by bit.
//
// Usage: gatelevel SENT RECEIVED DIVISOR QUIET
//   SENT      bytes to send on the rx pin, back to back as 8N1 frames, DIVISOR clock cycles a bit
//   RECEIVED  gets the bytes decoded from the tx pin
//   QUIET     once everything is sent, the run ends after QUIET cycles without a byte on tx
//
// A board still sending after four times the cycles it took to send to it is broken (a corner
// record per four pixels, the most the suppression lets through, is under three bytes a
// pixel): the run stops with exit status 3.
// As harris_fpga/link/simlink.py does in Amaranth's simulator: the rx line idles high for four
// bit times after reset, and each byte of tx is sampled in the middle of its bits, found from
// the falling edge of its start bit. stdout gets "cycles N", the cycles run since reset.

#include "Vnetlist.h"
#include "verilated.h"
#include "stream_drive.h"

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <vector>

namespace {

std::vector<uint8_t> read_all(const char* path) {
    std::vector<uint8_t> data;
    FILE* in = std::fopen(path, "rb");
    if (in == nullptr) {
        std::fprintf(stderr, "cannot open %s\n", path);
        std::exit(2);
    }
    for (int c; (c = std::fgetc(in)) != EOF;) data.push_back(static_cast<uint8_t>(c));
    std::fclose(in);
    return data;
}

// The level of the rx line at `cycle` of sending `data`, started at cycle 0: start bit, eight
// data bits LSB first, stop bit; high once everything is sent.
int rx_level(const std::vector<uint8_t>& data, uint64_t divisor, uint64_t cycle) {
    const uint64_t bit = cycle / divisor, byte = bit / 10, index = bit % 10;
    if (byte >= data.size() || index == 9) return 1;
    return index == 0 ? 0 : (data[byte] >> (index - 1)) & 1;
}

}  // namespace

int main(int argc, char** argv) {
    if (argc != 5) {
        std::fprintf(stderr, "usage: %s SENT RECEIVED DIVISOR QUIET\n", argv[0]);
        return 2;
    }
    const std::vector<uint8_t> sent = read_all(argv[1]);
    const uint64_t divisor = drive::parse(argv[3], "DIVISOR");
    const uint64_t quiet_limit = drive::parse(argv[4], "QUIET");
    if (divisor < 2) {
        std::fprintf(stderr, "DIVISOR must be at least 2\n");
        return 2;
    }
    FILE* out = std::fopen(argv[2], "wb");
    if (out == nullptr) {
        std::fprintf(stderr, "cannot open %s\n", argv[2]);
        return 2;
    }

    auto context = std::make_unique<VerilatedContext>();
    auto top = std::make_unique<Vnetlist>(context.get());
    top->rx = 1;
    drive::reset(*top);

    const uint64_t lead = 4 * divisor, end_of_send = lead + 10 * divisor * sent.size();
    uint64_t cycle = 0, quiet = 0;
    // The byte being received: cycles until its next sample (0: waiting for a start bit), the
    // bits sampled so far and their value.
    uint64_t countdown = 0;
    unsigned bits = 0, byte = 0;
    int last_tx = 1;
    while (cycle < end_of_send || quiet < quiet_limit) {
        if (cycle > 4 * end_of_send + quiet_limit) {
            std::fprintf(stderr, "the tx line is still busy at cycle %llu\n",
                         static_cast<unsigned long long>(cycle));
            return 3;
        }
        top->rx = cycle < lead ? 1 : rx_level(sent, divisor, cycle - lead);
        drive::tick(*top);
        ++cycle;
        const int tx = top->tx;
        if (countdown == 0) {
            if (last_tx && !tx) {
                countdown = divisor / 2 + divisor;      // the middle of the first data bit
                bits = byte = 0;
            }
        } else if (--countdown == 0) {
            if (bits < 8) {
                byte |= static_cast<unsigned>(tx) << bits++;
                countdown = divisor;
            } else if (tx) {                            // a stop bit: the byte is good
                std::fputc(static_cast<int>(byte), out);
            }
        }
        last_tx = tx;
        quiet = cycle < end_of_send || countdown != 0 || !tx ? 0 : quiet + 1;
    }
    std::fclose(out);
    std::printf("cycles %llu\n", static_cast<unsigned long long>(cycle));
    top->final();
    return 0;
}
